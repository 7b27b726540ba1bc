"""Helpers of the teaching console's tests: a real ``ilrl run --teacher web`` and a real browser.

Each test starts ``ilrl run single-box --teacher web --port 0`` (or another
experiment: the Panda shelf, the sorting example) as a child
process, reads the URL it prints, and drives the page with Playwright in
headless Chromium (Debian's ``chromium``, which ``make install`` installs where
missing: Playwright's own browser download is not reachable).
"""

from __future__ import annotations

import os
import queue
import shutil
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

pytest.importorskip("pybullet", exc_type=ModuleNotFoundError)
pytest.importorskip("starlette", exc_type=ModuleNotFoundError)
pytest.importorskip("uvicorn", exc_type=ModuleNotFoundError)
pytest.importorskip("imageio", exc_type=ModuleNotFoundError)
pytest.importorskip("playwright", exc_type=ModuleNotFoundError)

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "src"
#: The sorting example's source, for a checkout where it is not installed.
SORTING_SRC = ROOT / "examples" / "ilrl-sorting" / "src"
#: Where the tests put their screenshots for the docs, when set.
SHOTS = os.environ.get("ILRL_CONSOLE_SCREENSHOTS")


class WebRun:
    """A child ``ilrl run EXPERIMENT --teacher web --port 0`` and the URL it printed."""

    def __init__(
        self,
        out: Path,
        episodes: int,
        *extra: str,
        quiet: bool = True,
        experiment: str = "single-box",
    ) -> None:
        paths = [str(SRC), str(SORTING_SRC), *filter(None, [os.environ.get("PYTHONPATH")])]
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(paths), "PYTHONUNBUFFERED": "1"}
        argv = [sys.executable, "-m", "ilrl.cli", "run", experiment, "--teacher", "web"]
        argv += ["--port", "0", "--episodes", str(episodes), "--seed", "0", "--out", str(out)]
        argv += ["--no-figures", *(["--quiet"] if quiet else []), *extra]
        self.proc = subprocess.Popen(
            argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, text=True
        )
        self.lines: queue.Queue[str] = queue.Queue()
        self.stderr: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()
        self._errors = threading.Thread(
            target=lambda: self.stderr.extend(self.proc.stderr), daemon=True
        )
        self._errors.start()
        self.url = self._url()
        self.base, _, self.token = self.url.partition("/?token=")

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line)

    def _url(self) -> str:
        try:
            while True:
                line = self.lines.get(timeout=90)
                if "http://" in line:
                    return line.split("Teach in the browser: ", 1)[1].strip()
        except queue.Empty:
            self.kill()
            raise AssertionError("the run printed no URL: " + "".join(self.stderr)) from None

    def wait(self, timeout: float = 90) -> int:
        code = self.proc.wait(timeout)
        self._errors.join(10)  # all of its stderr read
        return code

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait(30)


@pytest.fixture
def web_run(tmp_path: Path) -> Iterator:
    runs: list[WebRun] = []

    def start(
        episodes: int,
        *extra: str,
        out: Path | None = None,
        quiet: bool = True,
        experiment: str = "single-box",
    ) -> WebRun:
        run = WebRun(out or tmp_path / "run", episodes, *extra, quiet=quiet, experiment=experiment)
        runs.append(run)
        return run

    yield start
    for run in runs:
        run.kill()


@pytest.fixture(scope="module")
def browser() -> Iterator:
    from playwright.sync_api import sync_playwright

    executable = shutil.which("chromium")
    assert executable, "chromium is missing: make install installs it (apt-get install chromium)"
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=executable, args=["--no-sandbox"])
        yield b
        b.close()


@pytest.fixture
def shoot(tmp_path: Path):
    """Save a screenshot of the whole page (and a copy for the docs when asked)."""

    def take(page, name: str) -> Path:
        # Every picture on the page drawn first (the figure comes with the state).
        page.wait_for_function(
            "() => [...document.images].every((i) => !i.src || (i.complete && i.naturalWidth > 0))",
            timeout=30_000,
        )
        path = tmp_path / f"{name}.png"
        page.screenshot(path=str(path), full_page=True)
        if SHOTS:
            Path(SHOTS).mkdir(parents=True, exist_ok=True)
            shutil.copy(path, Path(SHOTS) / f"{name}.png")
        return path

    return take
