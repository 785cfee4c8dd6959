"""Smooth random fields and the smoothstep ramp the synthetic generator paints and deforms with."""

from __future__ import annotations

import cv2
import numpy as np


def value_noise(rng: np.random.Generator, size: int, cells: int, aspect: float = 1.0) -> np.ndarray:
    """Smooth noise in [-1, 1]: a random ``cells`` x ``cells * aspect`` grid, bicubically enlarged."""
    grid = rng.uniform(-1, 1, (max(2, cells), max(2, int(round(cells * aspect)))))
    return np.clip(cv2.resize(grid.astype(np.float32), (size, size), interpolation=cv2.INTER_CUBIC), -1, 1)


def fractal_noise(
    rng: np.random.Generator, size: int, base_cells: int, octaves: int, aspect=1.0
) -> np.ndarray:
    """``octaves`` layers of :func:`value_noise`, each twice as fine and half as strong; in [-1, 1]."""
    out = np.zeros((size, size), np.float32)
    amplitude, total = 1.0, 0.0
    for k in range(octaves):
        out += amplitude * value_noise(rng, size, base_cells * 2**k, aspect)
        total += amplitude
        amplitude *= 0.5
    return out / total


def smoothstep(x):
    """The cubic 3x^2 - 2x^3 of x clipped to [0, 1]: 0 below 0, 1 above 1, smooth between."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)
