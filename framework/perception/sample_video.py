"""Short test videos made from real photographs that scikit-image ships (no download).

Used by the tests and the perception benchmark, and handy for trying ``hri perceive`` without a
camera: ``python -m framework.perception.sample_video out.avi``. The person is NASA astronaut
Eileen Collins (``skimage.data.astronaut()``); the no-face frames show other sample photographs
(coffee, a rocket). Frames are 640 x 480 BGR, written as MJPEG AVI (OpenCV's built-in codec).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from framework.core.errors import ConfigError

SIZE = (640, 480)


@dataclass(frozen=True)
class Shot:
    """``frames`` frames of a photograph: the astronaut at ``x`` (fraction of the frame width,
    moving to ``x_end``) with its head ``scale`` x the frame height, or a background photo."""

    frames: int
    photo: str = "astronaut"
    x: float = 0.5
    x_end: float | None = None
    scale: float = 0.9


def _photo(name: str) -> np.ndarray:
    try:
        from skimage import data  # optional: scikit-image (a test dependency)
    except ModuleNotFoundError:  # pragma: no cover - scikit-image is a test dependency
        raise ConfigError("sample videos need scikit-image (pip install scikit-image)") from None
    img = getattr(data, name)()
    if img.ndim == 2:
        img = np.stack([img] * 3, axis=-1)
    out: np.ndarray = cv2.cvtColor(img[..., :3].astype(np.uint8), cv2.COLOR_RGB2BGR)
    return out


def frame_of(shot: Shot, i: int, cache: dict[str, np.ndarray] | None = None) -> np.ndarray:
    cache = {} if cache is None else cache
    if shot.photo not in cache:
        cache[shot.photo] = _photo(shot.photo)
    img = cache[shot.photo]
    w, h = SIZE
    if shot.photo != "astronaut":
        return cv2.resize(img, SIZE, interpolation=cv2.INTER_AREA)
    canvas = np.full((h, w, 3), 90, np.uint8)
    side = int(h * shot.scale)
    person = cv2.resize(img, (side, side), interpolation=cv2.INTER_AREA)
    x = (
        shot.x
        if shot.x_end is None or shot.frames < 2
        else shot.x + (shot.x_end - shot.x) * i / (shot.frames - 1)
    )
    left = int(x * w - side / 2)
    top = 0
    x0, x1 = max(0, left), min(w, left + side)
    canvas[top : top + side, x0:x1] = person[:, x0 - left : x1 - left]
    return canvas


def write_video(path: str | Path, shots: list[Shot], fps: float = 30.0) -> Path:
    """Write ``shots`` one after the other to ``path`` (MJPEG AVI)."""
    path = Path(path)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), fps, SIZE)
    if not writer.isOpened():
        raise ConfigError(f"cannot write video {path}")
    cache: dict[str, np.ndarray] = {}
    try:
        for shot in shots:
            for i in range(shot.frames):
                writer.write(frame_of(shot, i, cache))
    finally:
        writer.release()
    return path


#: A person moves across the picture, leaves (other photos), and comes back.
DEFAULT_SHOTS = [Shot(40, x=0.35, x_end=0.65), Shot(30, photo="coffee"), Shot(30, x=0.5)]

if __name__ == "__main__":  # pragma: no cover
    out = write_video(sys.argv[1] if len(sys.argv) > 1 else "sample.avi", DEFAULT_SHOTS)
    print(out)
