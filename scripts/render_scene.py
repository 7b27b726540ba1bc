"""Pictures of the robot's world for the docs: the scene and one episode.

Renders the PyBullet tabletop in perspective with the CPU TinyRenderer
(headless, no GPU or display needed) and writes, into ``--out``
(``docs/_static`` by default):

- ``scene.png``: a stack of three boxes (the highlighted one red) on one side
  of the obstacle, the target (green) on the other, the two storage places
  (yellow) behind, with every reference point labelled: ``start_k``,
  ``target_k``, ``store_a_k``, ``store_b_k`` (``k`` the stack level) and
  ``rest``, where the hand waits between episodes.
- ``episode_strip.png``: the same task solved by the scripted teacher's plan,
  the paper's Fig. 4 strategy: one frame before the first step and one after
  each step.
- ``episode.gif``: the whole episode as an animation.
- ``console_scene.png`` and ``console_scene_panda.png``: the scene's
  picture as the teaching console shows it, for the same tabletop task and
  for a Panda task: the env's own camera, the box (item) to move outlined,
  its target marked, and every reference point labelled on a leader line
  clear of both (:mod:`ilrl.scene_labels`).

::

    python scripts/render_scene.py            # about 20 s on one core
    python scripts/render_scene.py --out /tmp/pictures

Needs the ``sim`` and ``plot`` extras (PyBullet, matplotlib and Pillow, which
matplotlib depends on).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

# The task shown: three boxes at the start, the bottom one highlighted, so the
# whole stack must move; the target lies on the far side of the obstacle but
# the straight path passes in front of it, so the base can be pushed once the
# top two are stored (normalised coordinates).
TASK = {"start": (0.18, 0.24), "target": (0.82, 0.28), "n_boxes": 3, "box_index": 0}
PLACES = ("start", "target", "store_a", "store_b")


@dataclass(frozen=True)
class Camera:
    """A perspective camera looking at the workspace from the front, above ``rest``."""

    eye: tuple[float, float, float] = (0.4, -0.86, 0.8)
    target: tuple[float, float, float] = (0.0, 0.02, 0.0)
    fov: float = 40.0

    def matrices(self, width: int, height: int, client) -> tuple[list[float], list[float]]:
        view = client.computeViewMatrix(self.eye, self.target, (0.0, 0.0, 1.0))
        projection = client.computeProjectionMatrixFOV(self.fov, width / height, 0.05, 5.0)
        return view, projection

    def project(self, points: np.ndarray, width: int, height: int, client) -> np.ndarray:
        """Pixel (column, row) of world points ``n x 3``, as the renderer draws them."""
        view, projection = self.matrices(width, height, client)
        # PyBullet's matrices are OpenGL's: 16 floats, column-major.
        m = np.asarray(projection).reshape(4, 4).T @ np.asarray(view).reshape(4, 4).T
        clip = np.c_[points, np.ones(len(points))] @ m.T
        ndc = clip[:, :3] / clip[:, 3:]
        return np.c_[(ndc[:, 0] + 1) / 2 * width, (1 - ndc[:, 1]) / 2 * height]


def render(env, camera: Camera, width: int, height: int) -> np.ndarray:
    """An RGB image of the env's world through ``camera``."""
    import pybullet

    client = env.sim.client
    view, projection = camera.matrices(width, height, client)
    _, _, rgba, _, _ = client.getCameraImage(
        width,
        height,
        view,
        projection,
        renderer=pybullet.ER_TINY_RENDERER,
        shadow=1,
        lightDirection=(0.1, -0.2, 1.0),
        lightAmbientCoeff=0.5,
        lightDiffuseCoeff=0.45,
        lightSpecularCoeff=0.05,
    )
    return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()


def make_env():
    from ilrl.tasks.tabletop import TabletopStackEnv

    env = TabletopStackEnv(max_boxes=3)
    env.reset(seed=0, options=TASK)
    return env


def draw_scene(
    env, camera: Camera, path: Path, width: int = 1400, height: int = 860, crop_top: int = 40
) -> None:
    """The scene with every reference point marked and labelled.

    ``crop_top`` rows are cut off the top, where the table runs on beyond the
    workspace to the horizon.
    """
    from matplotlib.figure import Figure

    image = render(env, camera, width, height)
    refs = env.reference_positions()
    names = [f"{place}_{k}" for place in PLACES for k in range(3)] + ["rest"]
    pixels = dict(
        zip(
            names,
            camera.project(np.array([refs[n] for n in names]), width, height, env.sim.client),
            strict=True,
        )
    )
    dpi = 200
    fig = Figure(figsize=(width / dpi, (height - crop_top) / dpi), dpi=dpi)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.imshow(image)
    ax.set_axis_off()
    ax.set_ylim(height - 0.5, crop_top - 0.5)
    # Each place's three levels get a column of labels to one side, so the
    # labels of a stack's boxes (5 cm apart) do not overlap.
    side = {"start": -1, "target": 1, "store_a": -1, "store_b": 1}
    label_style = {
        "fontsize": 5.2,
        "family": "monospace",
        "va": "center",
        "bbox": {"boxstyle": "round,pad=0.18", "fc": "white", "ec": "0.4", "lw": 0.4, "alpha": 0.9},
    }
    for place in PLACES:
        sign = side[place]
        for k in range(3):
            x, y = pixels[f"{place}_{k}"]
            ax.plot(x, y, "o", ms=2.4, mfc="white", mec="black", mew=0.5)
            ax.annotate(
                f"{place}_{k}",
                (x, y),
                xytext=(x + sign * 95, y - 38 * k + 14),
                ha="left" if sign > 0 else "right",
                arrowprops={"arrowstyle": "-", "lw": 0.4, "color": "0.25"},
                **label_style,
            )
    x, y = pixels["rest"]
    # rest floats above the table: a drop line to the point below it shows how high.
    foot = np.array([[*refs["rest"][:2], env.config.table_height]])
    fx, fy = camera.project(foot, width, height, env.sim.client)[0]
    ax.plot([x, fx], [y, fy], ls=(0, (2, 2)), lw=0.6, color="0.2")
    ax.plot(x, y, "o", ms=2.4, mfc="white", mec="black", mew=0.5)
    ax.annotate(
        "rest (the hand)",
        (x, y),
        xytext=(x + 110, y + 25),
        ha="left",
        arrowprops={"arrowstyle": "-", "lw": 0.4, "color": "0.25"},
        **label_style,
    )
    # The label on the obstacle's front face.
    lo, hi = env.config.obstacle_bounds
    front = np.array([[0.5 * (lo[0] + hi[0]), lo[1], 0.5 * env.config.obstacle_height]])
    (ox, oy) = camera.project(front, width, height, env.sim.client)[0]
    ax.text(ox, oy, "obstacle", ha="center", va="center", fontsize=6, color="white")
    fig.savefig(path, dpi=dpi)


def record_episode(env, camera: Camera, sequence, size: tuple[int, int], every: int):
    """Run ``sequence`` as the env's episode, rendering frames on the way.

    The executor steps the physics itself, so the frames come from wrapping
    ``pybullet.stepSimulation`` and the env's motion model (asked for a
    trajectory once at the start of each step) for the length of the episode.

    Returns:
        ``(frames, key_frames, info)``: every ``every``-th physics step; one
        frame before each step and one at the end, with their captions; and
        the env's ``info`` of the episode.
    """
    import pybullet

    width, height = size
    frames: list[np.ndarray] = []
    keys: list[tuple[np.ndarray, str]] = []
    real_step = pybullet.stepSimulation
    real_model = env.motion_model
    count = [0]

    def step_simulation(*args, **kwargs):
        real_step(*args, **kwargs)
        count[0] += 1
        if count[0] % every == 0:
            frames.append(render(env, camera, width, height))

    class Watched:
        def generate(self, step, scene, rng):
            index = len(keys)
            caption = "start" if index == 0 else f"after {index}: {sequence[index - 1]}"
            keys.append((render(env, camera, width, height), caption))
            return real_model.generate(step, scene, rng)

    pybullet.stepSimulation = step_simulation
    env.motion_model = Watched()
    try:
        _, reward, _, _, info = env.step(sequence)
    finally:
        pybullet.stepSimulation = real_step
        env.motion_model = real_model
    final = render(env, camera, width, height)
    keys.append((final, f"after {len(sequence)}: {sequence[-1]}  (reward {reward:.2f})"))
    frames.append(final)
    return frames, keys, info


def draw_strip(keys: list[tuple[np.ndarray, str]], path: Path, columns: int = 4) -> None:
    """The key frames in a grid, each with its caption."""
    from matplotlib.figure import Figure

    rows = -(-len(keys) // columns)
    h, w = keys[0][0].shape[:2]
    dpi = 150
    panel_w = 3.0
    fig = Figure(figsize=(columns * panel_w, rows * panel_w * h / w + 0.22 * rows), dpi=dpi)
    axes = fig.subplots(rows, columns, squeeze=False)
    fig.subplots_adjust(left=0.005, right=0.995, top=0.96, bottom=0.005, wspace=0.02, hspace=0.12)
    for ax in axes.flat:
        ax.set_axis_off()
    for ax, (image, caption) in zip(axes.flat, keys, strict=False):
        ax.imshow(image)
        ax.set_title(caption, fontsize=7.5, family="monospace", pad=2.5)
    fig.savefig(path, dpi=dpi)


def write_gif(frames: list[np.ndarray], path: Path, fps: float, hold_last: float = 1.5) -> None:
    from PIL import Image

    # One palette of 128 colours per frame: the scene has few, and the GIF stays small.
    images = [Image.fromarray(f).quantize(128, method=Image.Quantize.MEDIANCUT) for f in frames]
    durations = [round(1000 / fps)] * len(images)
    durations[-1] = round(1000 * hold_last)
    images[0].save(
        path, save_all=True, append_images=images[1:], duration=durations, loop=0, optimize=True
    )


def draw_console_scenes(out: Path) -> list[str]:
    """The console's labelled pictures: the tabletop's view of ``TASK`` and the Panda's."""
    from PIL import Image

    from ilrl.tasks.panda import PandaShelfEnv
    from ilrl.tasks.tabletop.console import TabletopView
    from ilrl.web.view import GenericView

    env = make_env()
    Image.fromarray(TabletopView().scene(env).image).save(out / "console_scene.png")
    env.close()
    panda = PandaShelfEnv(render_mode="rgb_array")
    panda.reset(seed=0, options={"fragile": True, "distance": 0.6, "bearing": -0.2})
    Image.fromarray(GenericView().scene(panda).image).save(out / "console_scene_panda.png")
    panda.close()
    return ["console_scene.png", "console_scene_panda.png"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "_static")
    parser.add_argument("--every", type=int, default=16, help="physics steps per GIF frame")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    from ilrl.tasks.tabletop import ScriptedTeacher

    started = time.perf_counter()
    camera = Camera()
    env = make_env()
    draw_scene(env, camera, args.out / "scene.png")
    sequence = ScriptedTeacher().plan(env)
    frames, keys, info = record_episode(env, camera, sequence, (520, 320), args.every)
    env.close()
    if not info["success"]:
        raise SystemExit(f"the planned sequence {sequence} failed: {info['reason']}")
    draw_strip(keys, args.out / "episode_strip.png")
    written = ["scene.png", "episode_strip.png", "episode.gif", *draw_console_scenes(args.out)]
    # The physics runs at 240 Hz; play the episode at twice its real speed.
    write_gif(frames, args.out / "episode.gif", fps=2 * 240 / args.every)
    print(f"sequence: {sequence}")
    print(f"reward {info['reward']:.3f}, work {info['work']:.3f} J, {len(frames)} GIF frames")
    for name in written:
        size = (args.out / name).stat().st_size
        print(f"wrote {args.out / name} ({size / 1024:.0f} KiB)")
    print(f"in {time.perf_counter() - started:.1f} s")


if __name__ == "__main__":
    main()
