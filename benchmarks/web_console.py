"""Responsiveness of the teaching console (``ilrl run --teacher web``), in a real browser.

Part 1 drives ``ilrl run single-box --teacher web --port 0`` with Playwright in
headless Chromium (Debian's ``chromium``) and answers every question (a
demonstration by typing, a proposal by approving). It prints, over the
answers, the median and 95th percentile of

- *answer*: from the click to the answer's result shown on the page (the
  request, the learner thread taking the job, the reply and the redraw);
- *question*: from a question drawn on the page to the answer's result
  shown, on the page's own clock (a teacher who answers at once: the
  page's redraw, the click, the round trip);
- *animation*: from the answer's result shown to the episode's animation
  shown (executing the episode, simulating it again with frames, encoding
  the GIF, the long poll and the image's loading).

Part 2 times, in this process, one episode's animation (frames of the
simulation, captions, GIF) for a 3- and a 7-step sequence, and its ratio to
the plain simulation of the same sequence (the baseline, measured here).

    PYTHONPATH=src python benchmarks/web_console.py [--episodes N] [--repeats R]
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

SRC = Path(__file__).resolve().parents[1] / "src"
BUILT = "grasp:start_0 displace:target_0 retract:rest"
SPLIT = (
    "grasp:start_1 displace:store_a_0 grasp:start_0 displace:target_0 "
    "grasp:store_a_0 displace:target_1 retract:rest"
)


def p95(values: list[float]) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(0.95 * (len(ordered) - 1)))]


def start(out: Path, episodes: int) -> tuple[subprocess.Popen, str]:
    env = {**os.environ, "PYTHONPATH": str(SRC), "PYTHONUNBUFFERED": "1"}
    argv = [sys.executable, "-m", "ilrl.cli", "run", "single-box", "--teacher", "web"]
    argv += ["--port", "0", "--episodes", str(episodes), "--out", str(out), "--quiet"]
    argv += ["--no-figures"]
    proc = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env
    )
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout], daemon=True).start()
    while True:
        line = lines.get(timeout=120)
        if "http://" in line:
            return proc, line.split("Teach in the browser: ", 1)[1].strip()


def browser_part(episodes: int) -> None:
    from playwright.sync_api import sync_playwright

    answers, questions, animations = [], [], []
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as p:
        proc, url = start(Path(tmp) / "run", episodes)
        b = p.chromium.launch(executable_path=shutil.which("chromium"), args=["--no-sandbox"])
        page = b.new_page()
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
              say = (text, kind, near) => {
                const done = /^(Approved|Demonstration taken)/.test(text);
                if (done) window.__result = performance.now();
                tell(text, kind, near);
              };
            }"""
        )
        previous = None
        try:
            while True:
                page.wait_for_function(
                    "(prev) => state && ((state.status === 'question' && state.question.id "
                    "!== prev) || state.status === 'finished')",
                    arg=previous,
                    timeout=120_000,
                )
                q = page.evaluate("state.status === 'question' ? state.question : null")
                if q is None:
                    break
                previous = q["id"]
                t0 = time.perf_counter()
                if q["kind"] == "propose":
                    page.get_by_role("button", name="Approve").click()
                    page.get_by_text("Approved:").wait_for()
                else:
                    page.get_by_label("Demonstration").fill(BUILT)
                    page.get_by_role("button", name="Submit demonstration").click()
                    page.get_by_text("Demonstration taken:").wait_for()
                t1 = time.perf_counter()
                answers.append(t1 - t0)
                shown, result = page.evaluate("[window.__shown, window.__result]")
                if shown is not None:  # the first question may be drawn before the hook is in
                    questions.append((result - shown) / 1000)
                page.wait_for_function(
                    "(n) => { const i = document.getElementById('last-img');"
                    " return i.alt.startsWith(`Animation of episode ${n}:`) && i.complete"
                    " && i.naturalWidth > 0; }",
                    arg=q["episode"],
                    timeout=60_000,
                )
                animations.append(time.perf_counter() - t1)
        finally:
            b.close()
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
            proc.wait(60)
    print(f"browser: {len(answers)} answers over {episodes} episodes (median / 95th percentile)")
    for name, values in (("answer", answers), ("question", questions), ("animation", animations)):
        print(
            f"  {name:<9} {1000 * statistics.median(values):7.0f} ms / "
            f"{1000 * p95(values):7.0f} ms  (max {1000 * max(values):.0f} ms)"
        )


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=12)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    browser_part(args.episodes)
    animation_part(args.repeats)


if __name__ == "__main__":
    main()
