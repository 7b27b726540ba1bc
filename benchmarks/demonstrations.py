"""Demonstrations: training the primitive library, segmenting, generating; accuracy.

Workload: the default library's training set (160 scripted-teacher
demonstrations of random 1-3 box tasks, each by a random human style); one
9-step demonstration (two boxes to the two storage places, the base pushed,
one box restacked) segmented repeatedly; one step generated repeatedly.

Prints the median times, the segmentation's ratio to one pass of all four
HMMs over the whole demonstration (the least any HMM segmentation must do),
and the exact-sequence rate of segmentation over ``--tasks`` random tasks
for scripted-teacher (human-style) and library-generated (robot-style)
trajectories, with the step confusions that remain.

With ``--stress``, also the exact-sequence rate under conditions the
default library was not trained on (more tremor and drift, sloppier end
points, constant hesitation, very fast or slow people, no pauses, a 15 Hz
recorder) and for stop-and-go robot motion.

    python benchmarks/demonstrations.py [--repeats 5] [--tasks 200] [--stress]

Goals (issue 5): training < 30 s, segmenting one 9-step demonstration < 0.5 s;
loading the shipped default library < 2 s (issue 20: a benchmark, not a timed
unit test).
"""

from __future__ import annotations

import argparse
import collections
import statistics
import time
from dataclasses import replace

import numpy as np

from ilrl.actions import ActionSequence, Step
from ilrl.tasks.tabletop import (
    HumanMotion,
    HumanStyle,
    PrimitiveLibrary,
    ScriptedTeacher,
    SymbolicTabletop,
    TabletopGeometry,
    TaskState,
    ViaPointMotion,
    perform,
    plan_sequence,
)
from ilrl.tasks.tabletop.library import (
    _default_library,
    _floor,
    _smoothed_velocity,
    resample,
    segment_features,
)

NINE = ActionSequence.parse(
    "grasp:start_2 displace:store_a_0 grasp:start_1 displace:store_b_0 grasp:start_0 "
    "push:target_0 grasp:store_b_0 displace:target_1 retract:rest"
)


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def accuracy(
    library: PrimitiveLibrary, n: int, motion=None, style=None
) -> tuple[float, collections.Counter]:
    """Exact rate over ``n`` tasks: the scripted teacher, or ``motion(rng)`` performing plans.

    ``style(rng, base)`` modifies each demonstration's random human style.
    """
    geometry = TabletopGeometry()
    teacher = ScriptedTeacher(seed=11)
    rng = np.random.default_rng(12)
    ok, confused = 0, collections.Counter()
    for i in range(n):
        env = SymbolicTabletop(geometry, seed=20_000 + i)
        env.reset(n_boxes=1 + i % 3, box_index=0 if i % 2 == 0 else None)
        if motion is not None or style is not None:
            intended = plan_sequence(env.task, env.reference_positions(), geometry.obstacle)
            mover = (
                motion(rng) if motion is not None else HumanMotion(style(HumanStyle.sample(rng)))
            )
            trajectory, _ = perform(intended, geometry.scene(env.task), mover, rng)
        else:
            demo = teacher.demonstrate(env)
            intended, trajectory = demo.intended, demo.trajectory
        read = library.segment(trajectory)
        ok += read == intended
        if read != intended:
            if len(read) != len(intended):
                confused[f"length {len(intended)} -> {len(read)}"] += 1
            else:
                for a, b in zip(intended, read, strict=True):
                    if a != b:
                        confused[f"{a} -> {b}"] += 1
    return ok / n, confused


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--tasks", type=int, default=200)
    parser.add_argument("--stress", action="store_true")
    args = parser.parse_args()

    train = median_time(PrimitiveLibrary.build_default, max(1, args.repeats // 2))
    print(f"train the default library: {train:.2f} s (goal < 30 s)")

    def load_default() -> None:
        _default_library.cache_clear()
        PrimitiveLibrary.default()

    load = median_time(load_default, args.repeats)
    print(f"load the shipped library:  {load * 1e3:.1f} ms (goal < 2 s)")

    library = PrimitiveLibrary.default()
    geometry = TabletopGeometry()
    task = TaskState((0.22, -0.15), (-0.2, -0.2), 3, 0)
    demo, _ = perform(
        NINE, geometry.scene(task), HumanMotion(HumanStyle()), np.random.default_rng(0)
    )
    assert library.segment(demo) == NINE
    seg = median_time(lambda: library.segment(demo), args.repeats)
    _, hand, gripper = resample(demo)
    feats = segment_features(
        hand, gripper, _floor(demo.references, hand), _smoothed_velocity(hand, 20.0)
    )
    one_pass = median_time(lambda: library.log_likelihoods(feats), args.repeats)
    print(
        f"segment a 9-step demonstration ({demo.duration:.1f} s, {len(demo)} samples): "
        f"{seg * 1e3:.1f} ms (goal < 500 ms); {seg / one_pass:.1f} x one pass of the 4 HMMs"
    )
    scene = geometry.scene(
        task, hand=geometry.references(task.start, task.target)["start_1"], holding=1
    )
    gen = median_time(
        lambda: library.generate(Step("displace", "store_a_0"), scene, np.random.default_rng(0)),
        args.repeats,
    )
    print(f"generate one displace: {gen * 1e3:.2f} ms")

    runs = {
        "scripted teacher (human style)": {},
        "library-generated (robot style)": {"motion": lambda rng: library},
    }
    if args.stress:
        runs.update(
            {
                "stress: tremor and drift x3": {
                    "style": lambda s: replace(s, tremor=3 * s.tremor, drift=3 * s.drift)
                },
                "stress: end points +-6 mm": {"style": lambda s: replace(s, end_error=0.006)},
                "stress: end points +-10 mm": {"style": lambda s: replace(s, end_error=0.010)},
                "stress: always hesitating": {"style": lambda s: replace(s, hesitation=1.0)},
                "stress: very fast (0.8 m/s)": {"style": lambda s: replace(s, mean_speed=0.8)},
                "stress: very slow (0.08 m/s)": {"style": lambda s: replace(s, mean_speed=0.08)},
                "stress: no pauses": {"style": lambda s: replace(s, pause=(0.0, 0.05))},
                "stress: 15 Hz recording": {"style": lambda s: replace(s, rate=15.0)},
                "stress: stop-and-go robot (240 Hz)": {
                    "motion": lambda rng: ViaPointMotion(rate=240.0, speed=rng.uniform(0.1, 0.5))
                },
            }
        )
    for kind, options in runs.items():
        rate, confused = accuracy(library, args.tasks, **options)
        print(f"segmentation, {kind}, {args.tasks} random tasks: {rate:.1%} exact")
        for what, count in confused.most_common(8):
            print(f"    {count:3d}  {what}")


if __name__ == "__main__":
    main()
