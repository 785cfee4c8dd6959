"""SSIM and PSNR of two images over a mask, and a binary erosion, for the re-render check
(:mod:`.render_check`): ``lap_model.metrics`` when it imports, else the same formulas in numpy, so that the
check runs in a Blender without torch.  Images are (H, W, 3) in [0, 1].
"""

from __future__ import annotations

import math

import numpy as np


def _gauss_filter(x: np.ndarray, sigma: float = 1.5, window: int = 11) -> np.ndarray:
    r = (window - 1) // 2
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k /= k.sum()
    x = np.pad(x, ((r, r), (r, r)), mode="symmetric")
    x = np.apply_along_axis(lambda row: np.convolve(row, k, mode="valid"), 1, x)
    return np.apply_along_axis(lambda col: np.convolve(col, k, mode="valid"), 0, x)


def _ssim_numpy(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    c1, c2 = 0.01**2, 0.03**2
    maps = []
    for ch in range(a.shape[2]):
        x, y = a[..., ch].astype(np.float64), b[..., ch].astype(np.float64)
        mx, my = _gauss_filter(x), _gauss_filter(y)
        vx, vy = _gauss_filter(x * x) - mx**2, _gauss_filter(y * y) - my**2
        vxy = _gauss_filter(x * y) - mx * my
        maps.append(((2 * mx * my + c1) * (2 * vxy + c2)) / ((mx**2 + my**2 + c1) * (vx + vy + c2)))
    s = np.mean(maps, axis=0)
    region = np.zeros_like(mask)
    region[5:-5, 5:-5] = True
    region &= mask
    return float(s[region].mean())


def _psnr_numpy(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    mse = float(((a.astype(np.float64) - b) ** 2).mean(-1)[mask].mean())
    return math.inf if mse == 0 else 10.0 * math.log10(1.0 / mse)


def image_metrics(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
    """(SSIM, PSNR) of two (H, W, 3) images in [0, 1] over ``mask`` (lap_model.metrics when present)."""
    try:
        import torch

        from lap_model import metrics
    except ImportError:
        return _ssim_numpy(a, b, mask), _psnr_numpy(a, b, mask)
    ta = torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32)).permute(2, 0, 1)[None]
    tb = torch.from_numpy(np.ascontiguousarray(b, dtype=np.float32)).permute(2, 0, 1)[None]
    tm = torch.from_numpy(np.ascontiguousarray(mask))[None]
    return float(metrics.ssim(ta, tb, tm)[0]), float(metrics.psnr(ta, tb, tm)[0])


def erode(mask: np.ndarray, pixels: int = 1) -> np.ndarray:
    """Binary erosion by a (2p+1)^2 square, outside the image counting as background."""
    m = np.pad(np.asarray(mask, dtype=bool), pixels, constant_values=False)
    out = np.ones(mask.shape, dtype=bool)
    k = 2 * pixels + 1
    for dy in range(k):
        for dx in range(k):
            out &= m[dy : dy + mask.shape[0], dx : dx + mask.shape[1]]
    return out
