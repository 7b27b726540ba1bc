"""The person's say over autonomous episodes, in a real page on a real ``ilrl run --teacher web``.

The sorting example (fast, no animations) with the ``pure-rl`` learner, which
acts alone from its second episode: the person switches on step-through,
stops episode 2's own sequence (a demonstration is asked for), lets episode
3's run (Go), and marks episode 3 "that was wrong" while episode 4's
sequence waits: episode 4 then asks for a demonstration in episode 3's
state. The store is checked against what was clicked.
"""

from __future__ import annotations

import numpy as np
import pytest

from ilrl.store import ExperienceStore

pytestmark = pytest.mark.slow

WAIT = 60_000  # ms


def next_question(page, previous: str | None) -> dict:
    page.wait_for_function(
        "(prev) => state && state.status === 'question' && state.question.id !== prev",
        arg=previous,
        timeout=WAIT,
    )
    return page.evaluate("state.question")


class Planner:
    """The sorting example's scripted teacher on the run's states (seed 0), to know what to type."""

    def __init__(self) -> None:
        from ilrl.experiments.config import default_config
        from ilrl.experiments.run import make_env, task_of
        from ilrl.tasks.base import TeacherRequest

        config = default_config("sorting")
        self.env = make_env(config)
        task = task_of(config)
        self.teacher = task.make_teacher(
            TeacherRequest("scripted", self.env, task.make_segmenter(), 0)
        )

    def plan(self, episode: int) -> str:
        """The plan for episode ``episode``'s state."""
        from ilrl.seeding import int_seed

        self.env.reset(seed=int_seed(0, episode, "env"))
        return str(self.teacher.plan(self.env))


def test_step_through_stop_go_and_that_was_wrong(web_run, browser, tmp_path, shoot):
    from playwright.sync_api import expect

    pytest.importorskip("ilrl_sorting")
    run = web_run(4, "--learner", "pure-rl", experiment="sorting")
    planner = Planner()
    page = browser.new_page(viewport={"width": 1280, "height": 1000})
    page.goto(run.url)
    field = page.get_by_label("Demonstration")
    submit = page.get_by_role("button", name="Submit demonstration")
    toggle = page.get_by_label("Step through: pause before each autonomous episode")
    kind = page.locator("#kind")

    q = next_question(page, None)
    assert (q["episode"], q["kind"]) == (1, "demonstrate")
    expect(toggle).not_to_be_checked()  # by default the robot runs on, as before
    toggle.check()
    expect(page.get_by_role("alert")).to_contain_text("wait for Go", timeout=WAIT)
    field.fill(planner.plan(1))
    submit.click()

    # Episode 2: its own sequence is shown, step by step, and waits.
    q = next_question(page, q["id"])
    assert (q["episode"], q["kind"]) == (2, "act")
    expect(kind).to_have_text("Go or Stop")
    stopped = q["proposal"]["sequence"]
    expect(page.locator("#proposal-seq")).to_have_text(stopped)
    expect(page.locator("#proposal-steps li")).to_have_count(len(stopped.split()))
    expect(page.get_by_role("button", name="Approve")).to_be_hidden()
    shoot(page, "console-step-through")
    page.get_by_role("button", name="Stop").click()
    q = next_question(page, q["id"])
    assert (q["episode"], q["kind"], q["cause"]) == (2, "demonstrate", "stopped")
    expect(page.locator("#why")).to_contain_text(f"you stopped its sequence {stopped}")
    field.fill(planner.plan(2))
    submit.click()

    # Episode 3: Go runs it.
    q = next_question(page, q["id"])
    assert (q["episode"], q["kind"]) == (3, "act")
    let_run = q["proposal"]["sequence"]
    page.get_by_role("button", name="Go").click()

    # Episode 4's sequence waits; episode 3 was wrong after all.
    q = next_question(page, q["id"])
    assert (q["episode"], q["kind"]) == (4, "act")
    expect(page.locator("#last-head")).to_have_text("Episode 3: autonomous", timeout=WAIT)
    page.get_by_role("button", name="That was wrong").click()
    q = next_question(page, q["id"])
    assert (q["episode"], q["kind"], q["cause"]) == (4, "demonstrate", "marked_wrong")
    expect(page.locator("#why")).to_contain_text("you marked episode 3 wrong")
    expect(page.locator("#wrong-note")).to_contain_text("Episode 3 is marked wrong")
    field.fill(planner.plan(3))  # in episode 3's state
    submit.click()
    assert run.wait(120) == 0, "".join(run.stderr)
    page.close()

    with ExperienceStore.open(tmp_path / "run" / "experience.sqlite", read_only=True) as store:
        eps = list(store)
        demos = [n for n, _ in store.demonstrations()]
    assert [e.outcome for e in eps] == [
        "demonstration", "autonomous_stopped", "autonomous", "marked_wrong",
    ]  # fmt: skip
    assert (eps[1].approved, str(eps[1].proposal)) == (False, stopped)
    assert (eps[2].approved, str(eps[2].proposal), str(eps[2].executed)) == (True, let_run, let_run)
    assert (eps[3].corrects, str(eps[3].proposal), str(eps[3].executed)) == (
        3,
        let_run,
        planner.plan(3),
    )
    assert np.array_equal(eps[3].state, eps[2].state)
    assert demos == [1, 2, 4]
