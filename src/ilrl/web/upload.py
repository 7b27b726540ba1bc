"""What an uploaded trajectory file declares, checked before numpy reads it.

A ``.npz`` file is a zip of ``.npy`` members, and each member's header
declares its dtype and shape. ``numpy.load`` allocates what the header
declares before it reads the data, so a 200-byte member that claims 10¹²
elements makes it try to allocate terabytes, and a 1.5 MB file of zeros
that inflates to gigabytes takes the server's memory and blocks the
learner's thread while it is read and segmented. :func:`check_npz` reads
only the zip's directory and each member's header (numpy's own
``read_magic`` and ``read_array_header_*``), and refuses, in one line, what
no trajectory of a task looks like: no zip of ``.npy`` members, a member
of objects (numpy would need pickle, which it never gets), or declared
arrays beyond the limits below. Nothing is inflated beyond the headers.
"""

from __future__ import annotations

import io
import math
import zipfile

import numpy as np

from ilrl.web.refusal import Refused

__all__ = ["MAX_ARRAY_BYTES", "MAX_MEMBERS", "MAX_SAMPLES", "check_npz"]

#: The most bytes the arrays of one file may declare, all members together.
#: A recorded 3-step single-box demonstration declares about 50 kB.
MAX_ARRAY_BYTES = 64 * 1024 * 1024
#: The most samples (rows of the longest member) a file may declare: a
#: 3-step demonstration has about 1,400; segmenting 100,000 takes under 1 s (0.75 s at
#: a load of 4.5 on the 2-core development machine), so the learner is not held long.
MAX_SAMPLES = 100_000
#: The most members one file may have (a demonstration file has 9).
MAX_MEMBERS = 64
#: The longest member header read (numpy's own limit for version 1.0 headers).
_MAX_HEADER = 65_535 + 16


def check_npz(raw: bytes, label: str) -> None:
    """Refuse an upload whose ``.npz`` members declare what no trajectory is.

    Args:
        raw: The file's bytes.
        label: The file's name as the person knows it, for the message.

    Raises:
        ~ilrl.web.refusal.Refused: For bytes that are no zip of ``.npy`` members, a member of
            objects, a member whose header is damaged, or declared arrays
            beyond :data:`MAX_ARRAY_BYTES`, :data:`MAX_SAMPLES` or
            :data:`MAX_MEMBERS`; the message names the file and what to do.
    """
    fix = "choose a trajectory file saved by ilrl (save_trajectory or save_demonstration)"
    if not raw.startswith(b"PK"):
        raise Refused(f"{label} is no usable trajectory: it is not an .npz file; {fix}")
    try:
        archive = zipfile.ZipFile(io.BytesIO(raw))
        members = archive.infolist()
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, NotImplementedError):
        raise Refused(
            f"{label} is no usable trajectory: the file is truncated or corrupted; {fix}"
        ) from None
    if len(members) > MAX_MEMBERS:
        raise Refused(
            f"{label} is no usable trajectory: it has {len(members)} members (a trajectory "
            f"file has fewer than {MAX_MEMBERS}); {fix}"
        )
    declared = 0
    with archive:
        for member in members:
            name = member.filename
            if not name.endswith(".npy"):
                raise Refused(
                    f"{label} is no usable trajectory: member {name!r} is no NumPy array; {fix}"
                )
            dtype, shape = _header(archive, member, label, fix)
            if dtype.hasobject:
                raise Refused(
                    f"{label} is no usable trajectory: member {name[:-4]!r} holds Python "
                    f"objects, which are never loaded (they could run code); {fix}"
                )
            if shape and shape[0] > MAX_SAMPLES:
                raise Refused(
                    f"{label} is too long: member {name[:-4]!r} declares {shape[0]:,} samples, "
                    f"more than the {MAX_SAMPLES:,} a trajectory may have; record a shorter "
                    f"one, or save it with fewer samples"
                )
            declared += math.prod(shape) * dtype.itemsize
            if declared > MAX_ARRAY_BYTES:
                raise Refused(
                    f"{label} is too large: its arrays declare more than "
                    f"{MAX_ARRAY_BYTES // 2**20} MiB (member {name[:-4]!r}); a trajectory "
                    f"takes well under 1 MiB; {fix}"
                )


def _header(
    archive: zipfile.ZipFile, member: zipfile.ZipInfo, label: str, fix: str
) -> tuple[np.dtype, tuple[int, ...]]:
    """A member's declared dtype and shape, from its ``.npy`` header alone."""
    from numpy.lib import format as npy

    damaged = f"{label} is no usable trajectory: member {member.filename!r} is damaged; {fix}"
    try:
        with archive.open(member) as handle:
            # Only the header is inflated: read() of a zip member stops at what is asked.
            head = io.BytesIO(handle.read(_MAX_HEADER))
        version = npy.read_magic(head)
        if version == (1, 0):
            shape, _, dtype = npy.read_array_header_1_0(head)
        elif version == (2, 0):
            shape, _, dtype = npy.read_array_header_2_0(head)
        else:
            raise ValueError(f"unsupported .npy version {version}")
    # numpy parses the header with ast.literal_eval (bounded by its max_header_size);
    # whatever a forged header makes it raise is a damaged member, never a 500.
    except (
        ValueError,
        TypeError,
        SyntaxError,
        RecursionError,
        MemoryError,
        OSError,
        EOFError,
        zipfile.BadZipFile,
        NotImplementedError,
        RuntimeError,
    ):
        raise Refused(damaged) from None
    if any(n < 0 for n in shape):
        raise Refused(damaged)
    return dtype, tuple(int(n) for n in shape)
