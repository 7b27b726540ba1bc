"""The tabletop's Figs. 2 and 3 by what they draw, on hand-built episodes and maps.

Read back from the artists: Fig. 2's episode labels (where, which colour), its
arrows (one per move, coloured by lift or push) and its counts; Fig. 3's
marker per target (shape and colours by strategy and proposal) and titles.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("matplotlib", exc_type=ModuleNotFoundError)

from matplotlib.colors import to_hex

from ilrl.actions import ActionSequence
from ilrl.records import Episode
from ilrl.tasks.tabletop.drawing import MOVE_COLORS
from ilrl.tasks.tabletop.figures import (
    STRATEGY_COLORS,
    PolicyMap,
    plot_demonstrations,
    plot_policy_map,
)
from ilrl.tasks.tabletop.task import TaskConfig

LIFT = ActionSequence.parse("grasp:start_0 displace:target_0 retract:rest")
PUSH = ActionSequence.parse("grasp:start_0 push:target_0 retract:rest")
# Lift the box aside, then push it from there to the target.
BOTH = ActionSequence.parse("grasp:start_0 displace:store_a_0 grasp:store_a_0 push:target_0")
RED, BLUE = MOVE_COLORS["displace"], MOVE_COLORS["push"]


def episode(n, outcome, executed, start, target=(0.85, 0.3)) -> Episode:
    decision, approved, proposal = {
        "autonomous": ("act", None, None),
        "proposal_accepted": ("propose", True, executed),
        "proposal_rejected": ("propose", False, LIFT),
        "demonstration": ("demonstrate", None, None),
    }[outcome]
    return Episode(
        episode=n,
        state=(*start, *target, 0.0, 0.0),
        decision=decision,
        approved=approved,
        proposal=proposal,
        executed=executed,
        reward=0.5,
        success=True,
        decision_score=None,
        time_s=0.1,
    )


RUN = [
    episode(1, "demonstration", LIFT, (0.15, 0.2)),
    episode(2, "autonomous", PUSH, (0.25, 0.3)),
    episode(3, "proposal_rejected", PUSH, (0.2, 0.8), (0.7, 0.8)),
    episode(4, "proposal_accepted", LIFT, (0.1, 0.6)),
    episode(5, "demonstration", BOTH, (0.3, 0.5)),
    episode(6, "demonstration", PUSH, (0.25, 0.65), (0.75, 0.65)),
]


def test_fig2_labels_each_demonstration_at_its_start_in_the_colour_of_its_moves():
    (ax,) = plot_demonstrations(RUN, TaskConfig()).axes
    labels = {
        t.get_text(): (tuple(np.round(t.xy, 12)), to_hex(t.get_color()))
        for t in ax.texts
        if t.get_text().isdigit()
    }
    assert labels == {
        "1": ((0.15, 0.2), RED),
        "3": ((0.2, 0.8), BLUE),
        "5": ((0.3, 0.5), "#333333"),  # lifted and pushed
        "6": ((0.25, 0.65), BLUE),
    }
    assert ax.get_title().startswith("Demonstrations: 4 (lifted in 2, pushed in 3)")


def test_fig2_draws_one_arrow_per_move_of_the_demonstrations_only():
    (ax,) = plot_demonstrations(RUN, TaskConfig()).axes
    arrows = [t for t in ax.texts if t.get_text() == "" and t.arrow_patch is not None]
    got = sorted(
        (to_hex(a.arrow_patch.get_edgecolor()), tuple(np.round(a.xyann, 12))) for a in arrows
    )
    store_a = tuple(TaskConfig().storage[0])
    assert got == sorted(
        [
            (RED, (0.15, 0.2)),  # episode 1: start to target, lifted
            (BLUE, (0.2, 0.8)),  # episode 3: pushed
            (RED, (0.3, 0.5)),  # episode 5: start to store_a, lifted ...
            (BLUE, tuple(np.round(store_a, 12))),  # ... and from there pushed
            (BLUE, (0.25, 0.65)),  # episode 6
        ]
    )


def test_fig2_of_a_run_without_demonstrations():
    (ax,) = plot_demonstrations(RUN[1:2] + RUN[3:4], TaskConfig()).axes
    assert not [t for t in ax.texts if t.get_text().isdigit()]
    assert ax.get_title().startswith("Demonstrations: 0 (lifted in 0, pushed in 0)")


def pmap() -> PolicyMap:
    targets = np.array([[0.7, 0.2], [0.7, 0.4], [0.7, 0.6], [0.7, 0.8]])
    return PolicyMap(
        start=(0.2, 0.5),
        n_boxes=2,
        targets=targets,
        after=[10, 20],
        strategies={10: ["lift", "push", "ask", "none"], 20: ["ask", "ask", "lift+push", "push"]},
        sequences={
            10: [str(LIFT), str(PUSH), None, "grasp:start_0 retract:rest"],
            20: [None, None, str(BOTH), str(PUSH)],
        },
        proposals={10: [None, None, None, None], 20: [str(LIFT), str(PUSH), None, None]},
        demonstrations={10: 1, 20: 2},
        skipped=[],
        episodes=20,
    )


def markers(ax) -> list[tuple[str, float, float, str, str]]:
    """Per target marker: shape, where, face and edge colour."""
    return [
        (
            line.get_marker(),
            float(line.get_xdata()[0]),
            float(line.get_ydata()[0]),
            to_hex(line.get_markerfacecolor()),
            to_hex(line.get_markeredgecolor()),
        )
        for line in ax.lines
        if line.get_zorder() == 4
    ]


def test_fig3_marks_each_target_by_its_strategy_and_proposal():
    fig = plot_policy_map(pmap(), TaskConfig())
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert len(panels) == 2
    white = "#ffffff"
    lift, push, both = (STRATEGY_COLORS[s] for s in ("lift", "push", "lift+push"))
    none = STRATEGY_COLORS["none"]
    assert markers(panels[0]) == [
        ("s", 0.7, 0.2, lift, lift),
        ("s", 0.7, 0.4, push, push),
        ("o", 0.7, 0.6, white, "#888888"),  # asks for a demonstration
        ("x", 0.7, 0.8, none, none),
    ]
    assert markers(panels[1]) == [
        ("o", 0.7, 0.2, white, lift),  # asks, proposing a lift
        ("o", 0.7, 0.4, white, push),
        ("s", 0.7, 0.6, both, both),
        ("s", 0.7, 0.8, push, push),
    ]
    assert panels[0].get_title() == "after 10 episodes (1 demonstration)\nlift 1, push 1, ask 1"
    assert panels[1].get_title() == "after 20 episodes (2 demonstrations)\nlift 0, push 1, ask 2"
    assert fig._suptitle.get_text() == "Strategy per target, start at (0.2, 0.5), 2 boxes"


def test_fig3_hides_the_panels_it_does_not_need():
    m = pmap()
    m.after = [10, 20, 30, 40, 50]
    m.strategies |= {k: m.strategies[10] for k in (30, 40, 50)}
    m.proposals |= {k: m.proposals[10] for k in (30, 40, 50)}
    m.demonstrations |= {30: 1, 40: 1, 50: 1}
    fig = plot_policy_map(m, TaskConfig())
    assert len(fig.axes) == 8
    assert [ax.get_title().split(" (")[0] for ax in fig.axes if ax.get_visible()] == [
        f"after {k} episodes" for k in m.after
    ]
