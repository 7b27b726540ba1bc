"""Every task is taught from the browser: the Panda shelf and the sorting example, in a real page.

Neither task builds a console of its own, so ``ilrl run ... --teacher web``
gives them the generic view built from the task contract
(:class:`~ilrl.web.view.GenericView`). Five episodes of each are taught
through the page: demonstrations typed in the Demonstration field, the first
proposal rejected (and the episode demonstrated), the others approved. The
page shows the state's table (and the Panda's own picture; the sorting
station draws none and has no preview), and the store is then checked
against what was clicked.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from ilrl.store import ExperienceStore

pytestmark = pytest.mark.slow

WAIT = 60_000  # ms: a Panda episode's simulation and its animation take a few seconds


def next_question(page, previous: str | None) -> dict | None:
    """Wait for a question other than ``previous``; ``None`` once the run is over."""
    page.wait_for_function(
        "(prev) => state && ((state.status === 'question' && state.question.id !== prev)"
        " || state.status === 'finished')",
        arg=previous,
        timeout=WAIT,
    )
    return page.evaluate("state.status === 'question' ? state.question : null")


def committed(page, episode: int) -> None:
    """Wait until the page shows episode ``episode`` or a later one as committed.

    A fast task's autonomous episodes can follow an answer within one poll, so the
    last-episode panel may already show a later episode than the one answered.
    """
    page.wait_for_function(
        "(n) => state && state.last && state.last.episode >= n", arg=episode, timeout=WAIT
    )


class Planner:
    """The task's scripted teacher on the run's own episodes (seed 0), to know what to type."""

    def __init__(self, experiment: str) -> None:
        from ilrl.experiments.config import default_config
        from ilrl.experiments.run import make_env, task_of
        from ilrl.tasks.base import TeacherRequest

        config = default_config(experiment)
        self.env = make_env(config)
        task = task_of(config)
        request = TeacherRequest("scripted", self.env, task.make_segmenter(), 0)
        self.teacher = task.make_teacher(request)

    def state(self, episode: int) -> np.ndarray:
        """Episode ``episode``'s state, as the run resets it."""
        from ilrl.seeding import int_seed

        state, _ = self.env.reset(seed=int_seed(0, episode, "env"))
        return np.asarray(state, dtype=float).ravel()

    def plan(self) -> str:
        """The scripted teacher's plan for the state last reset to."""
        return str(self.teacher.plan(self.env))

    def close(self) -> None:
        self.env.close()


def features(page) -> dict[str, float]:
    """The state's table on the page, by feature name."""
    rows = page.locator("#features-body tr")
    return {
        rows.nth(i).locator("th").inner_text(): float(rows.nth(i).locator("td").inner_text())
        for i in range(rows.count())
    }


@pytest.mark.parametrize("experiment", ["panda-shelf", "sorting"])
def test_five_episodes_of_a_task_without_its_own_console(experiment, web_run, browser, tmp_path):
    from playwright.sync_api import expect

    if experiment == "sorting":
        pytest.importorskip("ilrl_sorting")
    out = tmp_path / "run"
    run = web_run(5, experiment=experiment)
    planner = Planner(experiment)
    page = browser.new_page(viewport={"width": 1280, "height": 1000})
    page.goto(run.url)
    field = page.get_by_label("Demonstration")
    submit = page.get_by_role("button", name="Submit demonstration")

    typed: dict[int, str] = {}
    approved: dict[int, str] = {}
    rejected: dict[int, str] = {}
    seen_state: dict[int, dict[str, float]] = {}
    previous = None
    first = True
    while True:
        q = next_question(page, previous)
        if q is None:
            break
        previous, episode = q["id"], q["episode"]
        state = planner.state(episode)
        # The page's table is the episode's state, by the layout's feature names.
        expect(page.locator("#features")).to_be_visible()
        shown = features(page)
        assert np.allclose(list(shown.values()), state, atol=1e-3), (shown, state)
        seen_state[episode] = shown
        if first:
            first = False
            scene = page.get_by_role("img", name=re.compile("^Scene"))
            if experiment == "panda-shelf":  # the env's own picture, rendered
                scene.wait_for()
                assert page.evaluate("document.getElementById('scene-img').naturalWidth") > 0
                expect(page.get_by_role("button", name="Preview")).to_be_visible()
                expect(page.locator("#no-preview")).to_be_hidden()
            else:  # no picture, no preview: the table says it all
                assert scene.count() == 0 or not scene.is_visible()
                expect(page.get_by_role("button", name="Preview")).to_be_hidden()
                expect(page.locator("#no-preview")).to_contain_text("draws no episodes")
            assert q["kind"] == "demonstrate"
            # The vocabulary is the action space's; a typo is named with its step.
            field.fill("grasp:item jump:rest")
            submit.click()
            expect(page.get_by_role("alert")).to_contain_text(
                "step 2 (jump:rest) has unknown primitive 'jump'", timeout=WAIT
            )
            # Check dry-runs the plan on the env's own simulate.
            plan = planner.plan()
            field.fill(plan)
            page.get_by_role("button", name="Check").click()
            expect(page.locator("#dry-outcome")).to_contain_text("success", timeout=WAIT)
            assert stored(out) == 0
        if q["kind"] == "propose":
            proposal = q["proposal"]["sequence"]
            if not rejected:
                page.get_by_role("button", name="Reject").click()
                rejected[episode] = proposal
                q = next_question(page, previous)
                previous = q["id"]
                assert q["kind"] == "demonstrate" and q["episode"] == episode
            else:
                page.get_by_role("button", name="Approve").click()
                approved[episode] = proposal
                committed(page, episode)
                continue
        plan = planner.plan()
        field.fill(plan)
        submit.click()
        typed[episode] = plan
        committed(page, episode)
        if experiment == "panda-shelf" and episode == 1:  # drawn by the env's render_episode
            animation = page.get_by_role("img", name=re.compile("^Animation of episode 1"))
            animation.wait_for(timeout=WAIT)
    assert run.wait(120) == 0, "".join(run.stderr)
    planner.close()
    page.close()
    # Seed 0 asks for all three in both tasks.
    assert typed and approved and rejected, (typed, approved, rejected)

    with ExperienceStore.open(out / "experience.sqlite", read_only=True) as store:
        eps = {e.episode: e for e in store.episodes()}
        demos = dict(store.demonstrations())
    assert sorted(eps) == [1, 2, 3, 4, 5]
    for n, e in eps.items():
        if n in seen_state:
            assert np.allclose(e.state, list(seen_state[n].values()), atol=1e-3)
        if n in typed:  # what was typed is executed as typed
            assert str(e.executed) == typed[n] and str(demos[n].intended) == typed[n]
            assert e.decision.value in ("demonstrate", "propose")
            assert len(demos[n].trajectory) > 1  # the env's own performance of it, stored
            assert e.success
        if n in approved:
            assert e.approved is True and str(e.proposal) == str(e.executed) == approved[n]
            assert n not in demos
        if n in rejected:
            assert e.approved is False and str(e.proposal) == rejected[n] and n in typed
        if n not in typed and n not in approved:
            assert e.decision.value == "act" and n not in demos  # it acted alone
    assert set(demos) == set(typed)


def stored(out: Path) -> int:
    with ExperienceStore.open(out / "experience.sqlite", read_only=True) as store:
        return len(store)
