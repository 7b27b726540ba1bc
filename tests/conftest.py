"""Suite-wide rule: in CI, a missing extra fails the run instead of skipping tests.

The tests of the simulator, the demonstrations and the figures skip themselves
(``pytest.importorskip``) where an extra is not installed, so that a partial
install can still run the rest. In the project's own test command (``make
test``, which sets ``CI=true``, as CI does) every extra is installed, and a
skip for a missing one would hide a broken install behind a green run: there
each such skip becomes a failure that names the extra.

Only a *missing* module counts as a missing extra: every ``importorskip`` of
the suite passes ``exc_type=ModuleNotFoundError``, so a module that is
installed but fails to import (an ``ImportError`` inside it) is an error
everywhere, CI or not.
"""

from __future__ import annotations

import os
import re

import pytest

#: The extra (``pip install 'ilrl[EXTRA]'``) that provides each optional module.
EXTRA_OF_MODULE = {
    "pybullet": "sim",
    "gymnasium": "sim",
    "hmmlearn": "demos",
    "matplotlib": "plot",
    "sphinx": "docs",
    "sphinx_gallery": "docs",
    "myst_parser": "docs",
    "furo": "docs",
    "ray": "ray",
    "imageio": "video",
    "starlette": "web",
    "uvicorn": "web",
    "playwright": "dev",
    # Not an extra: the example task plugin, which make install installs.
    "ilrl_sorting": "examples/ilrl-sorting",
}

_COULD_NOT_IMPORT = re.compile(r"could not import '([\w.]+)'")


def ci() -> bool:
    """Whether this is the project's own test command (``CI`` set and not false)."""
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def missing_extra(report: pytest.CollectReport | pytest.TestReport) -> str | None:
    """The failure message for a skip caused by a missing extra, or ``None``."""
    if not report.skipped or not isinstance(report.longrepr, tuple):
        return None
    reason = str(report.longrepr[2])
    match = _COULD_NOT_IMPORT.search(reason)
    if match is None:
        return None
    module = match.group(1).split(".")[0]
    extra = EXTRA_OF_MODULE.get(module)
    if extra is None:
        return None
    return (
        f"the '{extra}' extra is missing ({reason.removeprefix('Skipped: ')}); with CI set, "
        f"a missing extra fails the run instead of skipping its tests: "
        + (f"pip install -e {extra}" if "/" in extra else f"pip install -e '.[{extra}]'")
        + " (make test installs every extra)"
    )


def _fail(report: pytest.CollectReport | pytest.TestReport, message: str) -> None:
    report.outcome = "failed"
    report.longrepr = message


@pytest.hookimpl(wrapper=True)
def pytest_make_collect_report(collector: pytest.Collector):
    report = yield
    message = missing_extra(report) if ci() else None
    if message is not None:
        _fail(report, message)
    return report


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo):
    report = yield
    message = missing_extra(report) if ci() else None
    if message is not None:
        _fail(report, message)
    return report


@pytest.fixture(params=[1, 2], ids=lambda n: f"threads{n}")
def torch_threads(request):
    """Run the test with torch at 1 and at 2 threads, restoring the count after.

    The thread count changes how BLAS blocks a product, so the summation order:
    a comparison of two orders must hold at either, as on another machine.
    """
    from _numerics import threads

    with threads(request.param):
        yield request.param


@pytest.fixture(autouse=True)
def _keep_thread_counts():
    """Restore torch's and numba's thread counts after each test that changed them.

    ``sweep.run_one`` limits its process to one thread; called in the test process,
    it would leave every later test (in a random order) at one thread, and a run
    compared with one in a subprocess at the default count.
    """
    import sys

    import torch

    before = torch.get_num_threads()
    numba = sys.modules.get("numba")
    try:
        numba_before = numba.get_num_threads() if numba is not None else None
    except Exception:  # no threading layer
        numba, numba_before = None, None
    yield
    if torch.get_num_threads() != before:
        torch.set_num_threads(before)
    if numba_before is not None and numba.get_num_threads() != numba_before:
        numba.set_num_threads(numba_before)
