"""The terminal teacher's picture window: shown only with a display, never a failure."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("hmmlearn", exc_type=ModuleNotFoundError)
pytest.importorskip("matplotlib")

import matplotlib.pyplot as plt

from ilrl.tasks.tabletop.teachers import _show_rendering

IMAGE = np.arange(4 * 5 * 3, dtype=np.uint8).reshape(4, 5, 3)


class _Rendering:
    """An env whose ``render`` gives a known picture (or ``None``, or fails)."""

    def __init__(self, image=IMAGE, error=None):
        self.image, self.error, self.calls = image, error, 0

    def render(self):
        self.calls += 1
        if self.error is not None:
            raise self.error
        return self.image


@pytest.fixture
def agg(monkeypatch):
    plt.switch_backend("Agg")
    plt.close("all")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    yield monkeypatch
    plt.close("all")


# Agg draws off screen and says it cannot show a window; here that is the point.
@pytest.mark.filterwarnings("ignore:FigureCanvasAgg is non-interactive")
@pytest.mark.parametrize("variable", ["DISPLAY", "WAYLAND_DISPLAY"])
def test_with_a_display_the_picture_is_shown_in_its_window(agg, variable):
    agg.setenv(variable, ":0")
    env = _Rendering()
    _show_rendering(env)
    assert env.calls == 1
    assert plt.get_figlabels() == ["ilrl workspace"]
    ax = plt.figure("ilrl workspace").axes[0]
    np.testing.assert_array_equal(ax.images[0].get_array(), IMAGE)
    assert not ax.axison
    _show_rendering(env)  # the same window again, not a second one
    assert plt.get_figlabels() == ["ilrl workspace"]


def test_without_a_display_nothing_is_rendered(agg):
    env = _Rendering()
    _show_rendering(env)
    assert env.calls == 0 and plt.get_fignums() == []
    agg.setenv("DISPLAY", "")
    _show_rendering(env)
    assert env.calls == 0 and plt.get_fignums() == []


def test_no_picture_or_a_failing_one_shows_nothing_and_raises_nothing(agg):
    agg.setenv("DISPLAY", ":0")
    _show_rendering(_Rendering(image=None))
    assert plt.get_fignums() == []
    failing = _Rendering(error=RuntimeError("no renderer"))
    _show_rendering(failing)
    assert failing.calls == 1 and plt.get_fignums() == []
