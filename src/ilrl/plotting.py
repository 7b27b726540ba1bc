"""Drawing figures without pyplot, saving them, and showing them (``pip install ilrl[plot]``).

Figures are drawn on :class:`matplotlib.figure.Figure` objects, without
pyplot's global state, so drawing needs no display and works in any thread.
:func:`save_figure` writes one atomically; :func:`show` hands such figures to
pyplot to display them (in a script, a notebook or the tutorials).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from ilrl.files import atomic_output

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "DECISION_COLORS",
    "DECISION_LABELS",
    "figure_outcome",
    "new_figure",
    "save_figure",
    "show",
]

#: Colour per episode outcome (:attr:`ilrl.records.Episode.outcome`; Figs. 5 and 6).
DECISION_COLORS = {
    "demonstration": "#c0392b",
    "proposal_rejected": "#8e44ad",
    "proposal_accepted": "#f0a30a",
    "autonomous": "#2e8b57",
}
#: Label per episode outcome.
DECISION_LABELS = {
    "demonstration": "demonstration",
    "proposal_rejected": "proposal rejected, then demonstrated",
    "proposal_accepted": "proposal accepted",
    "autonomous": "autonomous",
}


def figure_outcome(episode: Any) -> str:
    """The row of :data:`DECISION_COLORS` an episode is drawn in.

    An autonomous sequence that a person stopped, or marked wrong after it
    ran, is drawn with the rejected proposals: as there, the teacher said no
    to the learner's sequence and demonstrated.
    """
    outcome = episode.outcome
    return "proposal_rejected" if outcome in ("autonomous_stopped", "marked_wrong") else outcome


def new_figure(figsize: tuple[float, float]) -> Figure:
    """A constrained-layout figure of ``figsize`` inches, built without pyplot."""
    try:
        from matplotlib.figure import Figure
    except ImportError as error:  # pragma: no cover - depends on the installation
        raise ImportError(
            "drawing figures needs matplotlib; install it with `pip install ilrl[plot]`"
        ) from error
    return Figure(figsize=figsize, layout="constrained")


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Save ``fig`` as a PNG at ``path`` (written beside it and moved into place)."""
    path = Path(path)
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format="png", dpi=150, bbox_inches="tight", pad_inches=0.08)
    return path


def show(*figures: Figure) -> None:
    """Display figures drawn without pyplot, through pyplot.

    Each figure is registered with pyplot, then :func:`matplotlib.pyplot.show`
    is called: a script opens a window per figure, a notebook shows them
    inline, and sphinx-gallery, which finds figures through pyplot, puts them
    on the page. The figures stay open in pyplot until closed.

    Args:
        figures: Figures built by this module's ``plot_*`` functions (or any
            :class:`~matplotlib.figure.Figure` built without pyplot).
    """
    import matplotlib.pyplot as plt

    for fig in figures:
        if fig.canvas.manager is None:
            _adopt(fig)
    plt.show()


def _adopt(fig: Figure) -> None:
    """Make pyplot track ``fig``, as ``pyplot.figure(fig)`` does from matplotlib 3.11."""
    import matplotlib.pyplot as plt

    try:
        plt.figure(fig)
        return
    except ValueError:  # before 3.11: "The passed figure is not managed by pyplot"
        pass
    # Older versions: what 3.11's pyplot.figure(fig) does. These private names
    # exist from 3.7 (the oldest matplotlib ilrl[plot] accepts) to 3.11.
    from matplotlib import _pylab_helpers

    number = max(plt.get_fignums(), default=0) + 1
    manager = plt._get_backend_mod().new_figure_manager_given_figure(number, fig)
    _pylab_helpers.Gcf._set_new_active_manager(manager)
