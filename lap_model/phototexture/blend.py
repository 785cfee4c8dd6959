"""Blend the de-lit photos into one albedo and complete what no photo saw.

* Colours are equalised: each photo gets a per-channel gain onto the reference photo (the target)
  over the texels both see.
* Low frequencies come from the weighted mean of all photos; detail from the best-facing photo
  (weights raised to ``DETAIL_POWER``, a soft arg-max), so misregistered photos do not ghost.
* Unseen texels are completed by symmetry (the canonical frame is mirror-symmetric by construction),
  then by the network's own albedo, colour-matched; coverage is feathered.
* Outside the face region the colours are pushed outwards (push-pull), so that bilinear filtering and
  mipmaps at the mesh's rim never mix in background.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..surface import push_pull_fill

DETAIL_POWER = 8  # see _sharpen
GAIN_RANGE = (0.5, 2.0)
LOW_PASS_FRACTION = 1.0 / 64  # sigma of the low-pass, as a fraction of the texture size
FEATHER_FRACTION = 1.0 / 128  # sigma of the coverage feathering
FULL_WEIGHT = 0.33  # a texel with this total weight (cos^2 of 55 deg, full confidence) is fully covered


def _blur(image: np.ndarray, sigma: float) -> np.ndarray:
    """A Gaussian blur computed at a quarter of the size when sigma is large (same result, faster)."""
    h, w = image.shape[:2]
    if sigma >= 4.0 and min(h, w) >= 64:
        small = cv2.resize(image, (w // 4, h // 4), interpolation=cv2.INTER_AREA)
        small = cv2.GaussianBlur(small, (0, 0), sigma / 4.0, borderType=cv2.BORDER_REPLICATE)
        return cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)
    return cv2.GaussianBlur(image, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)


def low_pass(values: np.ndarray, weight: np.ndarray, sigma: float) -> np.ndarray:
    """Normalised convolution: blur(w * v) / blur(w), the local weighted mean of (T, T, 3) ``values``."""
    num = _blur(values * weight[..., None], sigma)
    den = _blur(weight, sigma)
    return num / np.maximum(den, 1e-8)[..., None]


def equalise(albedos: list[np.ndarray], weights: list[np.ndarray], reference: int) -> list[np.ndarray]:
    """Per-channel gains bringing each photo's colours onto the reference photo's over shared texels."""
    ref, ref_w = albedos[reference], weights[reference]
    out = []
    for a, w in zip(albedos, weights, strict=True):
        both = np.minimum(w, ref_w)
        total = float(both.sum())
        if total <= 1e-6 or a is ref:
            out.append(a)
            continue
        num = (ref * both[..., None]).sum((0, 1))
        den = np.maximum((a * both[..., None]).sum((0, 1)), 1e-6)
        gain = np.clip(num / den, *GAIN_RANGE).astype(np.float32)
        out.append(np.clip(a * gain, 0.0, 1.0))
    return out


def _sharpen(weight: np.ndarray) -> np.ndarray:
    """weight ** DETAIL_POWER (8) by repeated squaring: several times faster than ``**``."""
    out = weight * weight
    out *= out
    out *= out
    return out


def blend(albedos: list[np.ndarray], weights: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(albedo (T, T, 3), total weight (T, T)): weighted-mean low frequencies + best-facing detail."""
    size = albedos[0].shape[0]
    sigma = max(1.0, LOW_PASS_FRACTION * size)
    total = np.zeros_like(weights[0])
    mean = np.zeros_like(albedos[0])
    sharp_total = np.full_like(weights[0], 1e-30)
    detail = np.zeros_like(albedos[0])
    for a, w in zip(albedos, weights, strict=True):
        total += w
        mean += a * w[..., None]
        sharp = _sharpen(w)
        sharp_total += sharp
        detail += (a - low_pass(a, w, sigma)) * sharp[..., None]
    mean /= np.maximum(total, 1e-8)[..., None]
    out = low_pass(mean, total, sigma)
    out += detail / sharp_total[..., None]
    np.clip(out, 0.0, 1.0, out=out)
    return out, total
def coverage(total: np.ndarray) -> np.ndarray:
    """How fully each texel is seen, in [0, 1]: the total weight against ``FULL_WEIGHT`` (one photo
    facing the texel within about 55 deg), feathered so that the seams with the completed parts do not
    show."""
    seen = total > 0
    alpha = np.clip(total / FULL_WEIGHT, 0.0, 1.0).astype(np.float32)
    sigma = max(1.0, FEATHER_FRACTION * total.shape[0])
    feathered = cv2.GaussianBlur(alpha * seen, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
    return np.minimum(alpha, feathered).astype(np.float32)


def colour_match(source: np.ndarray, target: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """``source`` times the per-channel gain that matches it to ``target`` where ``weight`` is high
    (the sums taken at a quarter of the size: the gain is a global statistic)."""
    h, w = weight.shape
    small = (max(1, w // 4), max(1, h // 4))
    s, t, wt = (cv2.resize(np.ascontiguousarray(a), small, interpolation=cv2.INTER_AREA)
                for a in (source, target, weight))
    if float(wt.sum()) <= 1e-6:
        return source
    num = (t * wt[..., None]).sum((0, 1))
    den = np.maximum((s * wt[..., None]).sum((0, 1)), 1e-6)
    return np.clip(source * np.clip(num / den, *GAIN_RANGE), 0.0, 1.0).astype(np.float32)


def complete(albedo: np.ndarray, alpha: np.ndarray, fallback: np.ndarray, region: np.ndarray):
    """Fill unseen texels by symmetry, then by the colour-matched ``fallback``; push colours out past
    ``region`` (T, T) in [0, 1].  Returns (albedo, coverage by photos or their mirror image)."""
    alpha_m = alpha[:, ::-1]
    from_mirror = (1 - alpha) * alpha_m
    alpha_total = alpha + from_mirror
    known = albedo * alpha[..., None]
    known += albedo[:, ::-1] * from_mirror[..., None]  # weighted by alpha_total, not yet divided
    fallback = colour_match(fallback, known / np.maximum(alpha_total, 1e-6)[..., None], alpha_total * region)
    filled = known
    filled += fallback * (1 - alpha_total)[..., None]
    out = fill_outside_region(filled, region)
    np.clip(out, 0.0, 1.0, out=out)
    return out, alpha_total.astype(np.float32)


def fill_outside_region(values: np.ndarray, region: np.ndarray) -> np.ndarray:
    """``values`` inside ``region`` (soft, [0, 1]); outside it a push-pull extension of them, computed at
    a quarter of the size (it only has to be smooth)."""
    h, w = region.shape
    small = (max(1, w // 4), max(1, h // 4))
    weighted = cv2.resize(values * region[..., None], small, interpolation=cv2.INTER_AREA)
    weight = cv2.resize(region, small, interpolation=cv2.INTER_AREA)
    mean = weighted / np.maximum(weight, 1e-6)[..., None]
    coarse = push_pull_fill(mean, np.minimum(weight * 2.0, 1.0))
    up = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_LINEAR)
    out = values * region[..., None]
    out += up * (1 - region)[..., None]
    return out.astype(np.float32, copy=False)
