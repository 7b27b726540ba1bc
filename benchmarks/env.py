"""Throughput of the task envs: episodes per second by sequence length.

Prints, for the tabletop's 3-, 7- and 9-step sequences, the median CPU time of
one episode (``reset`` + ``step``), the episodes per second, the simulated
seconds and physics steps per episode, and the ratio to the bare
``stepSimulation`` loop over as many physics steps in the same world (measured
in this process, so the ratio is comparable across runs on a shared machine).

Then, for the Panda shelf task's 3-, 4- and 5-step sequences (at item
positions drawn by the episode's seed, each sequence where it succeeds), the
median CPU time of one episode, its episodes per second, and its ratio to the
tabletop's 3-step episode measured above in the same process.

    PYTHONPATH=src python benchmarks/env.py [--repeats N]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import pybullet

from ilrl.tasks.panda import PandaShelfEnv
from ilrl.tasks.tabletop import TabletopStackEnv

SEQUENCES = {
    3: ("grasp:start_0 displace:target_0 retract:rest", 1),
    7: (
        "grasp:start_1 displace:store_a_0 grasp:start_0 displace:target_0 "
        "grasp:store_a_0 displace:target_1 retract:rest",
        3,
    ),
    9: (
        "grasp:start_2 displace:store_a_0 grasp:start_1 displace:store_b_0 "
        "grasp:start_0 displace:target_0 grasp:store_b_0 displace:target_1 retract:rest",
        3,
    ),
}


#: The Panda's sequences, with the item's distance range (m) they work in and whether it is fragile.
PANDA_SEQUENCES = {
    3: ("grasp:item drop:bin retract:rest", (0.45, 0.75), False),
    4: ("reach:item place:pad grasp:pad drop:bin", (0.66, 0.84), False),
    5: ("reach:item place:pad grasp:pad place:shelf retract:rest", (0.66, 0.84), True),
}


def panda(repeats: int, tabletop_3: float) -> None:
    """The Panda shelf task's episodes, against the tabletop's 3-step one."""
    env = PandaShelfEnv()
    print(f"\n{'panda steps':>11} {'median ms':>10} {'episodes/s':>11} {'x tabletop 3':>12}")
    for n_steps, (text, (low, high), fragile) in PANDA_SEQUENCES.items():
        times = []
        for i in range(repeats):
            rng = np.random.default_rng(i)
            options = {
                "fragile": fragile,
                "distance": float(rng.uniform(low, high)),
                "bearing": float(rng.uniform(-0.4, 0.4)),
            }
            t0 = time.process_time()
            env.reset(seed=i, options=options)
            env.step(text)
            times.append(time.process_time() - t0)
        median = statistics.median(times)
        print(
            f"{n_steps:>11} {1e3 * median:>10.1f} {1 / median:>11.1f} {median / tabletop_3:>12.2f}"
        )
    env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30)
    args = parser.parse_args()
    env = TabletopStackEnv()
    print(
        f"{'steps':>5} {'median ms':>10} {'episodes/s':>11} {'sim s':>6} "
        f"{'physics steps':>13} {'x bare physics':>14}"
    )
    medians = {}
    for n_steps, (text, n_boxes) in SEQUENCES.items():
        times, bare = [], []
        for i in range(args.repeats):
            t0 = time.process_time()
            env.reset(seed=i, options={"n_boxes": n_boxes, "box_index": 0})
            *_, info = env.step(text)
            times.append(time.process_time() - t0)
            sim_time = float(info["trajectory"].t[-1])
            n_phys = round(sim_time / env.sim.time_step)
            env.reset(seed=i, options={"n_boxes": n_boxes, "box_index": 0})
            cid = env.sim.id
            t0 = time.process_time()
            for _ in range(n_phys):
                pybullet.stepSimulation(physicsClientId=cid)
            bare.append(time.process_time() - t0)
        median = statistics.median(times)
        medians[n_steps] = median
        print(
            f"{n_steps:>5} {1e3 * median:>10.1f} {1 / median:>11.1f} {sim_time:>6.2f} "
            f"{n_phys:>13d} {median / statistics.median(bare):>14.2f}"
        )
    env.close()
    panda(args.repeats, medians[3])


if __name__ == "__main__":
    main()
