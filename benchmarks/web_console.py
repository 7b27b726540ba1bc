"""Responsiveness of the teaching console (``ilrl run --teacher web``), in a real browser, per task.

Part 1 drives ``ilrl run EXPERIMENT --teacher web --port 0`` for each task's
experiment (by default ``single-box`` and ``stack`` of the tabletop,
``panda-shelf`` and the sorting example's ``sorting``: every registered
task) with Playwright in headless Chromium (Debian's ``chromium``) and
answers every question of the first N episodes of seeds 0..S-1: a
demonstration by typing the task's scripted plan for that episode, a
proposal by approving. It prints, per experiment and over
its answers, the median and 95th percentile of

- *question*: from a question drawn on the page to the answer's result
  shown, on the page's own clock (a teacher who answers at once: the
  page's redraw, the click, the round trip). Issue 28 must hold: p95 under
  1 s for every task;
- *answer*: from the click to the answer's result shown on the page (the
  request, the learner thread taking the job, the reply and the redraw),
  on this process's clock;
- *request*: the answer's request alone, from the page's ``fetch`` to its
  reply (the server, the learner thread taking the job, the loopback):
  what of *question* is not the page's, the browser's or the click's;
- *animation*: from the answer's result shown to the episode's animation
  shown (executing the episode, simulating it again with frames, encoding
  the GIF, the long poll and the image's loading), for the tasks that
  draw one (the sorting station draws none).

Part 2 times, in this process, one episode's animation (frames of the
simulation, captions, GIF) for a 3- and a 7-step sequence, and its ratio to
the plain simulation of the same sequence (the baseline, measured here).

    PYTHONPATH=src python benchmarks/web_console.py [--episodes N] [--seeds S]
        [--repeats R] [--experiments single-box,stack,panda-shelf,sorting]

It exits 1 when a task's *question* p95 is 1 s or more.
"""

from __future__ import annotations

import argparse
import os
import queue
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
#: The sorting example's source, for a checkout where it is not installed.
SORTING_SRC = ROOT / "examples" / "ilrl-sorting" / "src"
EXPERIMENTS = ("single-box", "stack", "panda-shelf", "sorting")
#: Issue 28's bound on the *question* time's 95th percentile, for every task.
BOUND_S = 1.0
BUILT = "grasp:start_0 displace:target_0 retract:rest"
SPLIT = (
    "grasp:start_1 displace:store_a_0 grasp:start_0 displace:target_0 "
    "grasp:store_a_0 displace:target_1 retract:rest"
)


def p95(values: list[float]) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(0.95 * (len(ordered) - 1)))]


def start(out: Path, episodes: int, experiment: str, seed: int) -> tuple[subprocess.Popen, str]:
    paths = [str(SRC), str(SORTING_SRC), *filter(None, [os.environ.get("PYTHONPATH")])]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(paths), "PYTHONUNBUFFERED": "1"}
    argv = [sys.executable, "-m", "ilrl.cli", "run", experiment, "--teacher", "web"]
    argv += ["--port", "0", "--episodes", str(episodes), "--out", str(out), "--quiet"]
    argv += ["--seed", str(seed), "--no-figures"]
    proc = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env
    )
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout], daemon=True).start()
    while True:
        line = lines.get(timeout=180)
        if "http://" in line:
            return proc, line.split("Teach in the browser: ", 1)[1].strip()


class Planner:
    """The task's scripted teacher on the run's own episodes: what to type."""

    def __init__(self, experiment: str, seed: int) -> None:
        sys.path[:0] = [str(SRC), str(SORTING_SRC)]
        from ilrl.experiments.config import default_config
        from ilrl.experiments.run import make_env, task_of
        from ilrl.tasks.base import TeacherRequest

        config = default_config(experiment)
        self.env = make_env(config)
        task = task_of(config)
        self.teacher = task.make_teacher(
            TeacherRequest("scripted", self.env, task.make_segmenter(), seed)
        )
        self.seed = seed

    def plans(self, episodes: int) -> dict[int, str]:
        """Each episode's plan, before the run starts: a question's clock must not time it."""
        from ilrl.seeding import int_seed

        found = {}
        for episode in range(1, episodes + 1):
            self.env.reset(seed=int_seed(self.seed, episode, "env"))
            found[episode] = str(self.teacher.plan(self.env))
        return found

    def close(self) -> None:
        self.env.close()


def browser_part(
    browser, experiment: str, episodes: int, seed: int, found: dict[str, list[float]]
) -> None:
    """One run of ``experiment`` taught in the browser; its times added to ``found``."""
    answers, questions, animations = found["answer"], found["question"], found["animation"]
    requests = found["request"]
    planner = Planner(experiment, seed)
    plans = planner.plans(episodes)
    planner.close()
    with tempfile.TemporaryDirectory() as tmp:
        proc, url = start(Path(tmp) / "run", episodes, experiment, seed)
        page = browser.new_page()
        page.goto(url)
        page.wait_for_function("typeof renderQuestion === 'function'")
        # The page's own clock: when a new question is drawn, and when an answer's result is.
        page.evaluate(
            """() => {
              const draw = renderQuestion, tell = say;
              renderQuestion = (q) => {
                if (q && q.id !== questionId) window.__shown = performance.now();
                draw(q);
              };
              const get = window.fetch;
              window.fetch = async (path, options) => {
                const t0 = performance.now(), r = await get(path, options);
                const answer = /api.(judge|demonstrate)/.test(path);
                if (answer) window.__request = performance.now() - t0;
                return r;
              };
              say = (text, kind, near) => {
                const done = /^(Approved|Demonstration taken)/.test(text);
                if (done) window.__result = performance.now();
                tell(text, kind, near);
              };
            }"""
        )
        # A question drawn before the hook was in is drawn again, so that it is timed too.
        page.evaluate(
            "() => { if (state && state.status === 'question')"
            " { questionId = null; render(state); } }"
        )
        previous = None
        try:
            while True:
                page.wait_for_function(
                    "(prev) => state && ((state.status === 'question' && state.question.id "
                    "!== prev) || state.status === 'finished')",
                    arg=previous,
                    timeout=180_000,
                )
                q = page.evaluate("state.status === 'question' ? state.question : null")
                if q is None:
                    break
                previous = q["id"]
                typed = plans[q["episode"]] if q["kind"] == "demonstrate" else None
                page.evaluate("window.__result = null")  # no earlier answer's result
                t0 = time.perf_counter()
                if q["kind"] == "propose":
                    page.get_by_role("button", name="Approve").click()
                else:
                    page.get_by_label("Demonstration").fill(typed)
                    page.get_by_role("button", name="Submit demonstration").click()
                # The result said (a fast task's next episodes may already have hidden it).
                page.wait_for_function("() => window.__result !== null", timeout=60_000)
                t1 = time.perf_counter()
                answers.append(t1 - t0)
                shown, result = page.evaluate("[window.__shown, window.__result]")
                questions.append((result - shown) / 1000)
                requests.append(page.evaluate("window.__request") / 1000)
                page.wait_for_function(
                    "(n) => state && state.last && state.last.episode >= n",
                    arg=q["episode"],
                    timeout=180_000,
                )
                if page.evaluate("state.last.animation") is not None:
                    page.wait_for_function(
                        "() => { const i = document.getElementById('last-img');"
                        " return i.alt.startsWith(`Animation of episode ${state.last.episode}:`)"
                        " && i.complete && i.naturalWidth > 0; }",
                        timeout=180_000,
                    )
                    animations.append(time.perf_counter() - t1)
        finally:
            page.close()
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
            proc.wait(60)


def browser_parts(experiments: list[str], episodes: int, seeds: int) -> bool:
    """Each experiment taught in the browser; whether every *question* p95 is under the bound."""
    from playwright.sync_api import sync_playwright

    ok = True
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=shutil.which("chromium"), args=["--no-sandbox"])
        print(
            f"browser: {episodes} episodes of seeds 0-{seeds - 1} per experiment "
            f"(median, 95th percentile, max, answers)"
        )
        print(f"  {'experiment':<12} {'measure':<9} {'median':>8} {'p95':>8} {'max':>8} {'n':>3}")
        try:
            for experiment in experiments:
                found: dict[str, list[float]] = {
                    "question": [],
                    "answer": [],
                    "request": [],
                    "animation": [],
                }
                for seed in range(seeds):
                    browser_part(browser, experiment, episodes, seed, found)
                for name, values in found.items():
                    if not values:
                        print(f"  {experiment:<12} {name:<9} {'-':>8} {'-':>8} {'-':>8}   0")
                        continue
                    print(
                        f"  {experiment:<12} {name:<9} {1000 * statistics.median(values):6.0f}"
                        f"ms {1000 * p95(values):6.0f}ms {1000 * max(values):6.0f}ms "
                        f"{len(values):>3}",
                        flush=True,
                    )
                if not found["question"] or p95(found["question"]) >= BOUND_S:
                    ok = False
                    print(f"  {experiment}: question p95 is not under {BOUND_S:.0f} s")
        finally:
            browser.close()
    return ok


def animation_part(repeats: int) -> None:
    from ilrl.animation import animation_bytes, caption_frames
    from ilrl.tasks.tabletop import TabletopStackEnv
    from ilrl.tasks.tabletop.console import TabletopView

    env = TabletopStackEnv()
    view = TabletopView()
    print("one episode's animation in this process (median over repeats)")
    print(f"  {'steps':>5} {'frames':>6} {'GIF kB':>7} {'animation ms':>12} {'x simulate':>10}")
    for text, n_boxes in ((BUILT, 1), (SPLIT, 2)):
        anim, plain = [], []
        for i in range(repeats):
            env.reset(seed=i, options={"n_boxes": n_boxes, "box_index": 0})
            sequence = env.to_sequence(text)
            t0 = time.perf_counter()
            env.simulate(sequence)
            plain.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            rendering = view.render_episode(env, sequence)
            images = caption_frames(rendering, sequence, view.outcome(rendering.info))
            data = animation_bytes(images, rendering.fps)
            anim.append(time.perf_counter() - t0)
        a, s = statistics.median(anim), statistics.median(plain)
        print(
            f"  {len(sequence):>5} {len(images):>6} {len(data) / 1000:>7.0f} "
            f"{1000 * a:>12.0f} {a / s:>10.1f}"
        )
    env.close()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=6, help="per run")
    parser.add_argument("--seeds", type=int, default=3, help="runs per experiment")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--experiments", default=",".join(EXPERIMENTS))
    args = parser.parse_args()
    ok = browser_parts([e for e in args.experiments.split(",") if e], args.episodes, args.seeds)
    if args.repeats > 0:
        animation_part(args.repeats)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
