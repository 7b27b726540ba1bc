"""``plotting.show``: figures drawn without pyplot reach pyplot, and so the tutorials' pages."""

from __future__ import annotations

import pytest

pytest.importorskip("matplotlib", exc_type=ModuleNotFoundError)

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from ilrl import plotting


@pytest.fixture
def shown(monkeypatch):
    """The calls of ``plt.show``, with pyplot's figures closed before and after."""
    plt.close("all")
    calls: list[tuple] = []
    monkeypatch.setattr(plt, "show", lambda *args, **kwargs: calls.append(args))
    yield calls
    plt.close("all")


def _drawn() -> Figure:
    fig = Figure(figsize=(3, 2))
    fig.add_subplot().plot([0, 1], [1, 0])
    assert fig.canvas.manager is None  # built without pyplot, as ilrl's figures are
    return fig


def _pyplot_figures() -> list[Figure]:
    return [plt.figure(n) for n in plt.get_fignums()]


def test_show_hands_the_figures_to_pyplot(shown, tmp_path):
    a, b = _drawn(), _drawn()
    plotting.show(a, b)
    assert _pyplot_figures() == [a, b]
    assert shown == [()]
    # What sphinx-gallery's scraper does with each open figure.
    for number in plt.get_fignums():
        plt.figure(number).savefig(tmp_path / f"{number}.png")
        assert (tmp_path / f"{number}.png").stat().st_size > 1000
    plotting.show(a)  # already tracked: not added twice
    assert _pyplot_figures() == [a, b]


def test_show_on_matplotlib_before_3_11(shown, monkeypatch):
    """Before 3.11 ``pyplot.figure`` refuses a figure it does not manage."""
    real_figure = plt.figure

    def old_figure(num=None, *args, **kwargs):
        if isinstance(num, Figure) and num.canvas.manager is None:
            raise ValueError("The passed figure is not managed by pyplot")
        return real_figure(num, *args, **kwargs)

    monkeypatch.setattr(plt, "figure", old_figure)
    already = real_figure()
    a = _drawn()
    plotting.show(a)
    monkeypatch.undo()
    assert _pyplot_figures() == [already, a]
    assert a.canvas.manager is not None and a.number == already.number + 1
