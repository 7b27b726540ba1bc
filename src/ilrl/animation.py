"""Episode animations: an env's frames as a captioned GIF or MP4 (``pip install ilrl[video]``).

:func:`animation_bytes` turns :class:`~ilrl.teaching.EpisodeFrames` into the
bytes of a GIF or an MP4, each frame captioned with the step being run
(``step 2/3: primitive:reference``) and the last one with the outcome, so
that an animation says what it shows. :func:`write_animation` writes one
atomically; the format follows the file's suffix. Encoding is imageio's
(MP4 through its ffmpeg plugin, whose binary ships with ``imageio-ffmpeg``).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ilrl.files import atomic_output
from ilrl.teaching import EpisodeFrames

__all__ = ["FORMATS", "animation_bytes", "caption_frames", "write_animation"]

#: The animation formats, by file suffix.
FORMATS = {".gif": "gif", ".mp4": "mp4"}


def _imageio() -> Any:
    try:
        import imageio.v3 as iio
    except ModuleNotFoundError as error:  # pragma: no cover - depends on the installation
        raise ImportError(
            "writing animations needs imageio; install it with `pip install 'ilrl[video]'`"
        ) from error
    return iio


def caption_frames(
    rendering: EpisodeFrames, sequence: Sequence[Any], outcome: str | None = None
) -> list[np.ndarray]:
    """The frames with a caption band: the step being run, and the outcome on the last frame.

    A caption wider than the frame is wrapped at spaces; the band is as tall
    as the longest caption needs, the same on every frame.

    Args:
        rendering: The frames of one run of ``sequence``.
        sequence: The sequence that ran (its steps' text is shown).
        outcome: Shown on the last frame (``None``: ``"done"``).

    Returns:
        One ``(height + band) x width x 3`` ``uint8`` image per frame.
    """
    from PIL import Image, ImageDraw, ImageFont

    steps = [str(s) for s in sequence]
    try:
        font = ImageFont.load_default(size=14)
    except TypeError:  # Pillow < 10.1: the fixed bitmap font
        font = ImageFont.load_default()
    measure = ImageDraw.Draw(Image.new("RGB", (1, 1)))
    texts = []
    for i, frame in enumerate(rendering.frames):
        if i == len(rendering.frames) - 1:
            text = outcome or "done"
        elif frame.step < len(steps):
            text = f"step {frame.step + 1}/{len(steps)}: {steps[frame.step]}"
        else:
            text = "settling"
        texts.append(f"t = {frame.time:4.1f} s  {text}")
    width = rendering.frames[0].image.shape[1] if rendering.frames else 0
    wrapped = [_wrap(t, font, width - 2 * _MARGIN, measure) for t in texts]
    top, bottom = measure.textbbox((0, 0), "Ag(_", font=font)[1::2]
    line = bottom - top + 4
    band = 2 * _MARGIN + line * max((len(w) for w in wrapped), default=1)
    out = []
    for frame, lines in zip(rendering.frames, wrapped, strict=True):
        h, w = frame.image.shape[:2]
        canvas = Image.new("RGB", (w, h + band), (32, 32, 32))
        canvas.paste(Image.fromarray(frame.image), (0, 0))
        draw = ImageDraw.Draw(canvas)
        for k, text in enumerate(lines):
            at = (_MARGIN, h + _MARGIN + k * line - top)
            draw.text(at, text, fill=(240, 240, 240), font=font)
        out.append(np.asarray(canvas))
    return out


#: Pixels around a caption's text.
_MARGIN = 6


def _wrap(text: str, font: Any, width: int, draw: Any) -> list[str]:
    """``text`` broken at spaces into lines no wider than ``width`` pixels (a longer word alone)."""
    lines: list[str] = []
    current = ""
    for word in text.split(" "):
        trial = f"{current} {word}" if current else word
        if current and draw.textlength(trial, font=font) > width:
            lines.append(current)
            current = word
        else:
            current = trial
    lines.append(current)
    return lines


def animation_bytes(images: Sequence[np.ndarray], fps: float, format: str = "gif") -> bytes:
    """Encode frames as a looping GIF or an H.264 MP4.

    Args:
        images: ``height x width x 3`` ``uint8`` frames, all of one size.
        fps: Frames per second of playback.
        format: ``"gif"`` or ``"mp4"``.
    """
    if format not in FORMATS.values():
        raise ValueError(f"format must be one of {sorted(FORMATS.values())}, got {format!r}")
    if not len(images):
        raise ValueError("an animation needs at least one frame")
    iio = _imageio()
    frames = np.stack([np.asarray(im, dtype=np.uint8) for im in images])
    if format == "gif":
        # The last frame (the outcome) is held for 2 s.
        durations = [1000.0 / fps] * (len(frames) - 1) + [2000.0]
        return iio.imwrite("<bytes>", frames, extension=".gif", duration=durations, loop=0)
    # H.264 wants even sizes: pad by a row or a column where needed.
    h, w = frames.shape[1:3]
    frames = np.pad(frames, ((0, 0), (0, h % 2), (0, w % 2), (0, 0)))
    import imageio.v2 as iio2

    # ffmpeg writes files, not buffers: through a private temporary directory.
    with tempfile.TemporaryDirectory(prefix="ilrl-mp4-") as tmp:
        path = Path(tmp) / "animation.mp4"
        with iio2.get_writer(
            path,
            format="FFMPEG",
            mode="I",
            fps=fps,
            codec="libx264",
            macro_block_size=1,
            pixelformat="yuv420p",
        ) as writer:
            for frame in frames:
                writer.append_data(frame)
        return path.read_bytes()


def write_animation(path: str | os.PathLike[str], images: Sequence[np.ndarray], fps: float) -> Path:
    """Write frames to ``path`` as a GIF or an MP4 (by its suffix), atomically.

    Raises:
        ValueError: For a suffix other than ``.gif`` or ``.mp4``.
    """
    path = Path(path)
    format = FORMATS.get(path.suffix.lower())
    if format is None:
        raise ValueError(
            f"{path}: an animation is written as .gif or .mp4, not {path.suffix or 'no suffix'!r}"
        )
    data = animation_bytes(images, fps, format)
    with atomic_output(path) as tmp:
        Path(tmp).write_bytes(data)
    return path
