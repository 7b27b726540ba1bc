"""The console's parts without a browser: typo messages, dry-run warnings, the figure, captions.

What the page shows of them is tested in the browser (``test_web_console.py``);
here each part is checked against what a person would otherwise have seen:
steps counted from 0 and an example from no task, a collision executed
without a word, a 6-pt figure zoomed into 0.96-1.04, captions cut at the
frame's edge, an ETA made of a person's answer times.
"""

from __future__ import annotations

import io
import re
import warnings

import numpy as np
import pytest

from ilrl.actions import ActionSequence
from ilrl.records import Episode
from ilrl.teaching import DryRun, EpisodeFrames, Frame, StepReport, Vocabulary
from ilrl.web.teacher import WebTeacher, check_steps
from ilrl.web.teacher import dry_run_warnings as dry_warnings

VOCABULARY = Vocabulary(
    {"grasp": "close the gripper", "push": "slide", "retract": "open and go"},
    {"start_0": "where the box is", "target_0": "the target", "rest": "where the hand waits"},
    "grasp:start_0 push:target_0 retract:rest",
)


@pytest.mark.parametrize(
    ("typed", "message"),
    [
        (
            "grasp:start_0 jump:rest",
            "step 2 (jump:rest) has unknown primitive 'jump'; use one of grasp, push, retract",
        ),
        (
            "grasp:start_0,push:moon",
            "step 2 (push:moon) has unknown reference point 'moon'; "
            "use one of start_0, target_0, rest",
        ),
        (
            "grasp:start_0 push:target_0 grasp",
            "step 3 (grasp) is malformed: write a step as primitive:reference, e.g. grasp:start_0",
        ),
        ("grasp:start_0:rest", "step 1 (grasp:start_0:rest) is malformed"),
    ],
)
def test_a_typo_is_named_by_its_step_from_1_with_the_tasks_own_example(typed, message):
    with pytest.raises(ValueError, match=re.escape(message)) as error:
        check_steps(typed, VOCABULARY)
    assert "open:door" not in str(error.value) and "\n" not in str(error.value)


def test_steps_of_the_vocabulary_pass():
    check_steps("grasp:start_0 push:target_0, retract:rest", VOCABULARY)
    check_steps("", VOCABULARY)  # the task's view names an empty sequence itself


def dry(*steps: StepReport, success: bool = True, outcome: str = "success") -> DryRun:
    return DryRun(" ".join(s.step for s in steps), steps, success, outcome, 1.0 * success)


def test_dry_run_warnings_name_what_will_happen():
    grasp = StepReport("grasp:start_0", "grasps the box at start_0")
    hit = StepReport("push:target_0", "hits the obstacle during this step; the robot stops")
    later = StepReport("retract:rest", "not run: the robot stopped before it", ran=False)
    idle = StepReport("retract:rest", "nothing moves: the hand is already at rest", True)
    assert dry(grasp, StepReport("retract:rest", "opens the gripper")) and not dry_warnings(
        dry(grasp, StepReport("retract:rest", "opens the gripper"))
    )
    collided = "collided with the obstacle at step 2 (push:target_0)"
    assert dry_warnings(dry(grasp, hit, later, later, success=False, outcome=collided)) == [
        "step 2 push:target_0 hits the obstacle during this step; the robot stops; steps 3-4 "
        "will not run",
        f"the task will not be solved: {collided}",
    ]
    assert dry_warnings(dry(grasp, success=False, outcome="failed: not at the target")) == [
        "the task will not be solved: failed: not at the target"
    ]
    assert dry_warnings(dry(idle, grasp)) == [
        "step 1 retract:rest does nothing: nothing moves: the hand is already at rest"
    ]


def episode(n: int, decision: str = "demonstrate", success: bool = True) -> Episode:
    seq = ActionSequence.parse("grasp:start_0 push:target_0 retract:rest")
    return Episode(n, (0.0,), decision, None, None, seq, float(success), success, None, 1.0, {})


def test_the_counts_figure_is_readable_from_the_first_episode_and_warns_of_nothing():
    from ilrl.web.figure import decisions_figure, decisions_png

    runs = [[], [episode(1)], [episode(1), *(episode(n, "act", n != 4) for n in range(2, 40))]]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # matplotlib's UserWarnings printed into the terminal
        for eps in runs:
            assert decisions_png(eps).startswith(b"\x89PNG")
    from matplotlib.text import Text

    fig = decisions_figure(runs[1])
    fig.savefig(io.BytesIO(), format="png")  # the tick labels exist once it is drawn
    sizes = {t.get_text(): t.get_fontsize() for t in fig.findobj(Text) if t.get_text()}
    assert "demonstrations (1)" in sizes and "episode" in sizes and "1" in sizes
    assert min(sizes.values()) >= 9, sizes
    low, high = fig.axes[1].get_ylim()
    assert low == 0 and high >= 3  # one episode's count of 1 is not zoomed into 0.96-1.04
    ticks = [t for t in fig.axes[1].get_yticks() if low <= t <= high]
    assert all(float(t).is_integer() for t in ticks)


def bright(image: np.ndarray) -> np.ndarray:
    return image.min(axis=2) > 160


def test_captions_wrap_inside_the_frame_and_lose_no_text():
    from ilrl.animation import caption_frames

    outcome = (
        "collided with the obstacle at step 2 (push:target_0); the robot stopped there, "
        "steps 3-4 did not run"
    )
    seq = ActionSequence.parse("grasp:start_0 push:target_0 retract:rest")

    def frames(width: int) -> list[np.ndarray]:
        black = np.zeros((120, width, 3), np.uint8)
        shots = tuple(Frame(black, t, min(int(t), 3)) for t in (0.0, 1.0, 2.0, 3.5))
        return caption_frames(EpisodeFrames(shots), seq, outcome)

    narrow, wide = frames(480), frames(2000)
    assert len({f.shape for f in narrow}) == 1  # one size for every frame of a GIF
    band = narrow[-1][120:]
    assert band.shape[0] > wide[-1].shape[0] - 120  # more lines than the one that fits
    columns = np.flatnonzero(bright(band).any(axis=0))
    assert columns.max() < 480 - 3  # nothing runs off the right edge
    # Every glyph is drawn: as many text pixels as on one unwrapped line.
    assert (
        abs(int(bright(band).sum()) - int(bright(wide[-1][120:]).sum()))
        < 0.03 * bright(wide[-1][120:]).sum()
    )


def test_the_progress_bar_shows_no_eta_made_of_a_persons_answers():
    from ilrl.experiments.run import _Progress

    assert WebTeacher.paced_by_a_person
    shown = {}
    for paced in (False, True):
        stream = io.StringIO()
        bar = _Progress(5, [], "bar", "single-box seed 0", stream, paced)
        bar.update(episode(1))
        bar.close()
        shown[paced] = stream.getvalue()
    assert re.search(r"<\d\d:\d\d", shown[False])  # a scripted teacher's run: an ETA
    assert "1/5" in shown[True] and "asked 1" in shown[True]
    assert not re.search(r"<|\?|ep/s|s/ep", shown[True]), shown[True]
