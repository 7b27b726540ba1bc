"""Silencing C-level output: what a C library prints is gone, the fds come back."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

SRC = Path(__file__).resolve().parents[2] / "src"

# printf through libc (buffered when stdout is a pipe, as for PyBullet's banner),
# raw writes to both fds, an exception inside the block, then ordinary printing.
SCRIPT = f"""
import ctypes, os, sys
sys.path.insert(0, {str(SRC)!r})
from ilrl.tasks.tabletop._stdio import silence_c_output

libc = ctypes.CDLL(None)
print("before", flush=False)
try:
    with silence_c_output():
        libc.printf(b"from C printf\\n")
        os.write(1, b"raw stdout\\n")
        os.write(2, b"raw stderr\\n")
        raise RuntimeError("inside")
except RuntimeError as error:
    print("caught", error)
os.write(2, b"stderr is back\\n")
libc.printf(b"printf is back\\n")
libc.fflush(None)
print("after")
"""


def test_c_output_is_silenced_and_the_fds_are_restored_after_an_error():
    result = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout == "before\ncaught inside\nprintf is back\nafter\n"
    assert result.stderr == "stderr is back\n"


def test_importing_and_connecting_pybullet_prints_nothing():
    code = (
        f"import sys; sys.path.insert(0, {str(SRC)!r})\n"
        "from ilrl.tasks.tabletop.bullet import BulletSim\n"
        "sim = BulletSim(); sim.step(); sim.close()\n"
        "print('done')\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout == "done\n"
    assert result.stderr == ""
