"""Issue 29 for ``--config``: bounded reading and bounded messages.

A huge file is refused before it is read, a deeply nested one without a
RecursionError, a megabyte-long value is quoted in a few dozen characters,
20,000 bad keys give 20 lines and "and N more", and integers print as
integers.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from ilrl.experiments.config import MAX_CONFIG_BYTES, ConfigError, load_config


def refusal(path: Path) -> str:
    with pytest.raises(ConfigError) as caught:
        load_config(path, "single-box")
    return str(caught.value)


def test_a_file_over_the_limit_is_refused_before_it_is_read(tmp_path: Path, monkeypatch):
    path = tmp_path / "huge.toml"
    with path.open("wb") as f:  # sparse: 3 GB that take no disk
        f.truncate(3 * 2**30)
    monkeypatch.setattr(Path, "read_bytes", lambda self: pytest.fail("read whole"))
    text = refusal(path)
    assert f"larger than {MAX_CONFIG_BYTES} bytes" in text and "\n" not in text


def test_a_file_that_grows_past_the_limit_is_read_no_further(tmp_path: Path, monkeypatch):
    path = tmp_path / "c.toml"
    path.write_text("[learner]\n")
    real = Path.stat

    def small(self, *args, **kwargs):  # the size it had when it was asked: 10 bytes
        result = real(self, *args, **kwargs)
        if self != path:
            return result
        fields = list(result)
        fields[6] = 10  # st_size
        return os.stat_result(fields)

    path.write_bytes(b"#" * (MAX_CONFIG_BYTES + 10))
    monkeypatch.setattr(Path, "stat", small)
    assert "larger than" in refusal(path)


@pytest.mark.parametrize(
    "text",
    [
        "[learner]\nx = " + "[" * 600 + "]" * 600 + "\n",  # past the TOML reader's recursion
        "a = " + "{b = " * 600 + "1" + "}" * 600 + "\n",
        "[learner]\nx = " + "[" * 40 + "]" * 40 + "\n",  # within it, past 32 levels
        "[" + ".".join(["t"] * 40) + "]\nx = 1\n",
    ],
)
def test_deep_nesting_is_refused_without_a_recursion_error(tmp_path: Path, text: str):
    path = tmp_path / "deep.toml"
    path.write_text(text)
    message = refusal(path)
    assert "nest" in message and "\n" not in message


def test_a_megabyte_value_is_quoted_short(tmp_path: Path):
    path = tmp_path / "long.toml"
    path.write_text('[learner]\nmax_length = "' + "x" * 1_000_000 + '"\n')
    message = refusal(path)
    assert len(message) < 400 and "(1000002 characters)" in message


def test_twenty_thousand_bad_keys_give_twenty_lines_and_a_count(tmp_path: Path):
    path = tmp_path / "keys.toml"
    path.write_text("[learner]\n" + "".join(f"k{i} = 1\n" for i in range(20_000)))
    lines = refusal(path).split("\n")
    assert lines[0].endswith("20000 problems in the configuration:")
    assert len(lines) == 22 and lines[-1] == "  - and 19980 more"


def test_a_huge_key_is_cut_short(tmp_path: Path):
    path = tmp_path / "key.toml"
    path.write_text("[learner]\n" + "k" * 100_000 + " = 1\n")
    message = refusal(path)
    assert len(message) < 500 and "unknown key" in message


@pytest.mark.parametrize(
    ("value", "shown"),
    [(9223372036854775807, "got 9223372036854775807"), (33, "got 33"), (-1, "got -1")],
)
def test_integers_print_as_integers(tmp_path: Path, value: int, shown: str):
    path = tmp_path / "int.toml"
    path.write_text(f"[learner]\nmax_length = {value}\n")
    message = refusal(path)
    assert message.endswith(f"[learner] max_length: must be an integer in 1..32, {shown}")


def test_a_success_lengthscale_that_would_crash_a_run_is_refused(tmp_path: Path):
    path = tmp_path / "ls.toml"
    path.write_text("[learner]\nsuccess_lengthscale = 1e-50\n")
    assert refusal(path).endswith(
        "[learner] success_lengthscale: must be in [1e-06, 1e+06], got 1e-50"
    )
