"""Only each member's header of an upload is inflated (:func:`ilrl.web.upload.check_npz`).

A member's data is never read by the check: a member with a valid header
whose data would fail the zip's CRC check (read only when a member is read
to its end) passes it; numpy reads the file afterwards, and refuses it then.
"""

from __future__ import annotations

import io
import zipfile

from numpy.lib import format as npy

from ilrl.web.upload import check_npz


def test_a_members_data_is_not_read_only_its_header():
    header = io.BytesIO()
    npy.write_array_header_1_0(
        header, {"descr": "|u1", "fortran_order": False, "shape": (100_000,)}
    )
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("t.npy", header.getvalue() + bytes(range(256)) * 391)
    raw = out.getvalue()
    crc = zipfile.ZipFile(io.BytesIO(raw)).infolist()[0].CRC.to_bytes(4, "little")
    assert raw.count(crc) == 2  # the local header's and the directory's
    broken = raw.replace(crc, bytes(b ^ 0xFF for b in crc))
    with zipfile.ZipFile(io.BytesIO(broken)) as z, z.open("t.npy") as member:
        try:
            member.read()
        except zipfile.BadZipFile as error:
            assert "CRC" in str(error)
        else:
            raise AssertionError("a member read to its end is checked against its CRC")
    assert check_npz(broken, "f.npz") is None


def test_an_empty_member_is_an_array_not_damage():
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as z:
        for name, shape in (("none.npy", (0,)), ("rows.npy", (0, 3)), ("cols.npy", (5, 0))):
            header = io.BytesIO()
            npy.write_array_header_1_0(
                header, {"descr": "<f8", "fortran_order": False, "shape": shape}
            )
            z.writestr(name, header.getvalue())
    assert check_npz(out.getvalue(), "f.npz") is None
