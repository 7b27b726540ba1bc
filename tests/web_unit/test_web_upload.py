"""What an uploaded ``.npz`` may declare (:func:`ilrl.web.upload.check_npz`), at each limit.

Each file is built here from its ``.npy`` headers alone (numpy's own
``write_array_header_*``), so a test states exactly what the file declares;
each refusal is checked by its whole message, which the page shows as it is.
"""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pytest
from numpy.lib import format as npy

from ilrl.web.refusal import Refused
from ilrl.web.upload import MAX_ARRAY_BYTES, MAX_MEMBERS, MAX_SAMPLES, check_npz

FIX = "choose a trajectory file saved by ilrl (save_trajectory or save_demonstration)"


def header(shape: tuple[int, ...], descr: str = "<f8", version: tuple[int, int] = (1, 0)) -> bytes:
    """A ``.npy`` header that declares ``shape`` of ``descr`` (and no data)."""
    out = io.BytesIO()
    d = {"descr": descr, "fortran_order": False, "shape": shape}
    if version == (1, 0):
        npy.write_array_header_1_0(out, d)
    else:
        npy.write_array_header_2_0(out, d)
    return out.getvalue()


def archive(**members: bytes) -> bytes:
    """A zip of the named members (``name`` without ``.npy`` where the name says so)."""
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)
    return out.getvalue()


def refusal(raw: bytes, label: str = "f.npz") -> str:
    with pytest.raises(Refused) as caught:
        check_npz(raw, label)
    assert caught.value.status == 400
    return str(caught.value)


def test_the_documented_limits():
    assert MAX_ARRAY_BYTES == 64 * 2**20 and MAX_SAMPLES == 100_000 and MAX_MEMBERS == 64


def test_a_real_npz_passes():
    out = io.BytesIO()
    np.savez(out, t=np.zeros(5), x=np.zeros((5, 3)), flags=np.zeros(5, dtype=bool))
    assert check_npz(out.getvalue(), "ok.npz") is None


def test_bytes_that_are_no_zip():
    assert refusal(b"\x00" * 300, "a.bin") == (
        f"a.bin is no usable trajectory: it is not an .npz file; {FIX}"
    )
    assert refusal(b"", "e.npz").startswith("e.npz is no usable trajectory: it is not an .npz")


def test_a_zip_that_is_cut_short():
    assert refusal(b"PK\x03\x04" + b"junk" * 50) == (
        f"f.npz is no usable trajectory: the file is truncated or corrupted; {FIX}"
    )


def test_members_up_to_the_limit_pass_and_one_more_is_refused():
    each = header((1,))
    check_npz(archive(**{f"m{i}.npy": each for i in range(MAX_MEMBERS)}), "ok.npz")
    many = archive(**{f"m{i}.npy": each for i in range(MAX_MEMBERS + 1)})
    assert refusal(many) == (
        f"f.npz is no usable trajectory: it has 65 members (a trajectory file has fewer "
        f"than 64); {FIX}"
    )


def test_a_member_that_is_no_array():
    raw = archive(**{"t.npy": header((2,)), "notes.txt": b"hello"})
    assert refusal(raw) == (
        f"f.npz is no usable trajectory: member 'notes.txt' is no NumPy array; {FIX}"
    )


def test_a_member_of_objects_is_refused_by_its_name():
    assert refusal(archive(**{"things.npy": header((2,), "|O")})) == (
        "f.npz is no usable trajectory: member 'things' holds Python objects, which are "
        f"never loaded (they could run code); {FIX}"
    )


def test_samples_up_to_the_limit_pass_and_one_more_is_refused():
    check_npz(archive(**{"t.npy": header((MAX_SAMPLES, 3))}), "ok.npz")
    check_npz(archive(**{"t.npy": header((), "<f8")}), "ok.npz")  # a scalar has no rows
    assert refusal(archive(**{"t.npy": header((MAX_SAMPLES + 1,), "|b1")})) == (
        "f.npz is too long: member 't' declares 100,001 samples, more than the 100,000 a "
        "trajectory may have; record a shorter one, or save it with fewer samples"
    )


def test_declared_bytes_are_counted_over_all_members_up_to_the_limit():
    half = MAX_ARRAY_BYTES // 2  # bytes, as 1-byte elements in rows of 1,000
    rows = half // 1000
    assert rows * 1000 == half - half % 1000
    exact = archive(**{"a.npy": header((rows, 1000), "|u1"), "b.npy": header((rows, 1000), "|u1")})
    check_npz(exact, "ok.npz")  # under the limit together
    at_limit = archive(**{"a.npy": header((), f"<U{MAX_ARRAY_BYTES // 4}")})
    check_npz(at_limit, "ok.npz")  # exactly the limit
    over = archive(**{"a.npy": header((), f"|S{MAX_ARRAY_BYTES + 1}")})
    assert refusal(over) == (
        "f.npz is too large: its arrays declare more than 64 MiB (member 'a'); a trajectory "
        f"takes well under 1 MiB; {FIX}"
    )
    # Each member alone is under the limit; the second takes the sum over it.
    three_quarters = f"|S{3 * MAX_ARRAY_BYTES // 4}"
    both = archive(**{"a.npy": header((), three_quarters), "b.npy": header((), three_quarters)})
    assert "(member 'b')" in refusal(both)


def test_the_declared_bytes_are_elements_times_their_size():
    # 8-byte floats: 8,388,609 of them are one byte over 64 MiB in rows under the sample limit.
    over = archive(**{"x.npy": header((2, 4_194_305), "<f8")})
    assert "more than 64 MiB (member 'x')" in refusal(over)
    check_npz(archive(**{"x.npy": header((2, 4_194_304), "<f8")}), "ok.npz")


def test_a_version_2_header_is_read():
    check_npz(archive(**{"t.npy": header((3, 2), version=(2, 0))}), "ok.npz")
    assert "declares 100,001 samples" in refusal(
        archive(**{"t.npy": header((100_001,), version=(2, 0))})
    )


@pytest.mark.parametrize(
    "member",
    [
        b"",  # no header at all
        b"\x93NUMPY\x03\x00" + b"\x00" * 20,  # a version numpy reads, but not as 1.0 or 2.0
        b"\x93NUMPY\x01\x00\x10\x00{'descr': 1}    \n",  # no dtype
        npy.magic(1, 0) + b"\x20\x00" + b"{'descr':'<f8','shape':(-1,)," + b" " * 2 + b"}\n",
        header((3,))[:-5],  # cut short inside the header
    ],
)
def test_a_damaged_member_is_named(member):
    assert refusal(archive(**{"t.npy": member})) == (
        f"f.npz is no usable trajectory: member 't.npy' is damaged; {FIX}"
    )


def test_a_negative_dimension_is_damage_not_a_small_array():
    out = io.BytesIO()
    text = "{'descr': '<f8', 'fortran_order': False, 'shape': (4, -3), }"
    text += " " * (63 - len(text)) + "\n"
    out.write(npy.magic(1, 0) + len(text).to_bytes(2, "little") + text.encode())
    assert refusal(archive(**{"neg.npy": out.getvalue()})) == (
        f"f.npz is no usable trajectory: member 'neg.npy' is damaged; {FIX}"
    )
