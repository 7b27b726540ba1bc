"""Issue 29 for :mod:`ilrl.files`: paths the file system cannot name, and its errors in words."""

from __future__ import annotations

import errno
import os
import sqlite3
from pathlib import Path

import pytest

from ilrl.files import check_path, describe_os_error, directory_lock, hold_directory


@pytest.mark.parametrize(
    "make",
    [
        lambda tmp: tmp / ("a" * 256),  # one byte over NAME_MAX
        lambda tmp: tmp / ("é" * 128) / "x",  # 256 bytes in UTF-8, in the middle
        lambda tmp: tmp / "ok" / ("b" * 1000) / "run",
    ],
)
def test_a_name_over_the_file_systems_limit_is_refused_in_one_line(tmp_path: Path, make):
    path = make(tmp_path)
    with pytest.raises(ValueError) as caught:
        check_path(path, "--out")
    text = str(caught.value)
    assert "\n" not in text and len(text) < 400
    assert text.startswith("--out ") and "bytes long" in text and "at most 255 bytes" in text


def test_a_path_over_path_max_and_a_nul_are_refused(tmp_path: Path):
    deep = tmp_path.joinpath(*["d" * 200] * 25)  # every name fits; the whole does not
    with pytest.raises(ValueError, match=r"the path is .* bytes long"):
        check_path(deep, "--config")
    with pytest.raises(ValueError, match="NUL"):
        check_path("a\0b", "--out")
    with pytest.raises(ValueError, match="empty"):
        check_path("  ", "--out")


def test_a_path_that_fits_is_returned(tmp_path: Path):
    assert check_path(tmp_path / ("a" * 255), "--out") == tmp_path / ("a" * 255)
    assert check_path("runs/x", "--out") == Path("runs/x")


@pytest.mark.parametrize(
    ("error", "words"),
    [
        (OSError(errno.ENOSPC, "No space left on device", "/x/episodes.csv"), "no space left"),
        (OSError(errno.ENAMETOOLONG, "File name too long", "/x/" + "a" * 5000), "255 bytes"),
        (PermissionError(errno.EACCES, "Permission denied", "/x"), "not writable"),
        (OSError(errno.EROFS, "Read-only file system"), "read-only"),
        (sqlite3.OperationalError("database or disk is full"), "the disk is full"),
        (sqlite3.OperationalError("disk I/O error"), "is the disk full"),
    ],
)
def test_os_errors_are_said_in_words_in_one_short_line(error, words):
    text = describe_os_error(error)
    assert words in text and "\n" not in text and len(text) < 400
    assert "Errno" not in text


def test_a_directory_that_is_not_writable_says_so(tmp_path: Path, monkeypatch):
    real = os.open

    def refuse(path, flags, *args):  # as for a user without write permission (tests run as root)
        if str(path).endswith(".lock"):
            raise PermissionError(errno.EACCES, "Permission denied", str(path))
        return real(path, flags, *args)

    monkeypatch.setattr(os, "open", refuse)
    with pytest.raises(OSError) as caught, directory_lock(tmp_path):
        pass
    assert f"{tmp_path} is not writable" in str(caught.value)
    assert "remove what stands there" not in str(caught.value)

    class Refused(Exception):
        pass

    with pytest.raises(Refused) as caught:
        hold_directory(tmp_path, "run", Refused)
    text = str(caught.value)
    assert text.startswith(f"cannot use --out {tmp_path}: ") and "is not writable" in text
    assert "Errno" not in text and "\n" not in text
