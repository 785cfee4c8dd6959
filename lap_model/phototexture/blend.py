"""Blend the de-lit photos into one albedo and complete what no photo saw.

* Colours are equalised: each photo gets a per-channel gain onto the reference photo (the target)
  over the face texels both see.
* What one photo shows and the others do not (an occluder, a cast shadow, a highlight) is voted out:
  :func:`consensus` down-weights, texel by texel, a photo far from the median of the photos.
* Low frequencies come from the weighted mean of all photos; detail from the photos that face the
  texel best (weights raised to ``DETAIL_POWER``, a soft arg-max), so misregistered photos do not ghost.
* Unseen texels are completed by symmetry (the canonical frame is mirror-symmetric by construction),
  then by the network's own albedo, colour-matched; coverage is feathered.
* Outside the face region the colours are pushed outwards (push-pull), so that bilinear filtering and
  mipmaps at the mesh's rim never mix in background.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..surface import push_pull_fill

DETAIL_POWER = 2  # see _sharpen.  8 until 0.7 (nearly one photo's detail); with the photos denoised
# and the views fitted to each other, squared weights average more photos' detail and less of one photo's
# noise.  On the tuning collections 10-19 (photos denoised; research/tune_texture.py), 8 / 4 / 2 / 1
# gave texture PSNR 26.62 / 26.66 / 26.70 / 26.73 dB and held-out SSIM 0.804 / 0.806 / 0.808 / 0.809;
# 2 keeps a best-facing detail against ghosting at almost the mean's gain (docs/texture.md, 0.8)
GAIN_RANGE = (0.5, 2.0)
LOW_PASS_FRACTION = 1.0 / 64  # sigma of the low-pass, as a fraction of the texture size
FEATHER_FRACTION = 1.0 / 128  # sigma of the coverage feathering
# A texel with this total weight is fully covered: another photo facing it within 55 deg (cos^2, full
# confidence), or the target (weight factor 2) within 73 deg, as 0.3's 0.33 with a factor of 4 did.
FULL_WEIGHT = 0.165


def _blur(image: np.ndarray, sigma: float) -> np.ndarray:
    return cv2.GaussianBlur(image, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)


def _channels(values: np.ndarray) -> np.ndarray:
    """(H, W) -> (H, W, 3): per-pixel factors as an image cv2 multiplies channel by channel (numpy's
    broadcast over a last axis of 3 is several times slower)."""
    return cv2.merge([values, values, values])


def _factor(size: int, sigma: float) -> int:
    """The low frequencies are computed at 1 / factor of the size (the same result, much cheaper)."""
    return 4 if sigma >= 4.0 and size >= 64 else 1


def _shrink(values: np.ndarray, factor: int) -> np.ndarray:
    if factor == 1:
        return values
    h, w = values.shape[:2]
    return cv2.resize(values, (max(1, w // factor), max(1, h // factor)), interpolation=cv2.INTER_AREA)


def _grow(values: np.ndarray, size: int) -> np.ndarray:
    if values.shape[0] == size:
        return values
    return cv2.resize(values, (size, size), interpolation=cv2.INTER_LINEAR)


def gains(albedos: list[np.ndarray], weights: list[np.ndarray], reference: int) -> list[np.ndarray]:
    """Per-channel gains bringing each photo's colours onto the reference photo's over the texels both
    see (``GAIN_RANGE``); 1 where they share none.  A global statistic: the sums are taken at a quarter
    of the size."""
    albedos = [_shrink(np.ascontiguousarray(a, dtype=np.float32), 4) for a in albedos]
    weights = [_shrink(np.ascontiguousarray(w, dtype=np.float32), 4) for w in weights]
    ref = albedos[reference].reshape(-1, 3).astype(np.float64)
    ref_w = weights[reference].ravel()
    out = []
    for i, (a, w) in enumerate(zip(albedos, weights, strict=True)):
        both = np.minimum(w.ravel(), ref_w).astype(np.float64)
        if i == reference or float(both.sum()) <= 1e-6:
            out.append(np.ones(3, np.float32))
            continue
        # sums by einsum, not BLAS: on a busy 2-core machine a threaded BLAS call on a few thousand
        # texels costs tens of milliseconds of spinning
        num = np.einsum("i,ij->j", both, ref)
        den = np.maximum(np.einsum("i,ij->j", both, a.reshape(-1, 3).astype(np.float64)), 1e-6)
        out.append(np.clip(num / den, *GAIN_RANGE).astype(np.float32))
    return out


def equalise(albedos: list[np.ndarray], weights: list[np.ndarray], reference: int) -> list[np.ndarray]:
    """The albedos times their :func:`gains`, clipped to [0, 1]."""
    return [a if i == reference else np.clip(a * g, 0.0, 1.0)
            for i, (a, g) in enumerate(zip(albedos, gains(albedos, weights, reference), strict=True))]


CONSENSUS_MIN_PHOTOS = 3  # a texel needs this many photos for a majority to outvote one of them
CONSENSUS_SEEN = 0.05  # a photo takes part in a texel's vote where its weight is at least this
CONSENSUS_SCALE = 0.1  # a colour this far from the median (relative to its luminance) keeps 1/2 its weight
CONSENSUS_SIGMA = 1.5  # blur of the deviations (geometry-grid texels): occluders and shadows are regions


def consensus(albedos: list[np.ndarray], weights: list[np.ndarray]) -> list[np.ndarray]:
    """Per-photo factors (G, G) in [0, 1] that down-weight, texel by texel, a photo whose colour departs
    from the median of the photos that see the texel: an occluder, a cast shadow or a highlight is in
    one photo and not in the others, and a weighted mean would keep a share of it in the texture.

    The vote is the per-channel median of the equalised colours of the photos seeing a texel (each photo
    one vote, whatever its weight); a photo's deviation from it is its RGB distance relative to the
    median's luminance, blurred over ``CONSENSUS_SIGMA`` texels; its factor is the Cauchy weight
    1 / (1 + (deviation / ``CONSENSUS_SCALE``)^2), rescaled so that the most agreeing photo keeps 1
    (the texel stays covered).  Factors are 1 where fewer than ``CONSENSUS_MIN_PHOTOS`` photos see it.
    What is voted out are regions, so the vote is taken at half the size (a quarter of the cost)."""
    size = weights[0].shape
    if len(albedos) < CONSENSUS_MIN_PHOTOS:
        return [np.ones(size, np.float32) for _ in weights]
    factor = 2 if size[0] >= 64 else 1
    albedos = [_shrink(np.ascontiguousarray(a, dtype=np.float32), factor) for a in albedos]
    seen = np.stack([_shrink(np.ascontiguousarray(w, dtype=np.float32), factor) >= CONSENSUS_SEEN
                     for w in weights])
    median = seen_median(np.stack(albedos), seen)
    scale = np.maximum(median.mean(-1), 0.05) * np.float32(CONSENSUS_SCALE)
    agreement = []
    for albedo in albedos:
        deviation = np.sqrt(((albedo - median) ** 2).sum(-1)) / scale
        deviation = _blur(deviation.astype(np.float32), CONSENSUS_SIGMA / factor)
        agreement.append(1.0 / (1.0 + deviation * deviation))
    stacked = np.stack(agreement) * seen
    stacked /= np.maximum(stacked.max(0), 1e-6)
    stacked[:, seen.sum(0) < CONSENSUS_MIN_PHOTOS] = 1.0
    return [cv2.resize(f.astype(np.float32), size[::-1], interpolation=cv2.INTER_LINEAR) * (w > 0)
            for f, w in zip(stacked, weights, strict=True)]


def seen_median(colours: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """(H, W, 3) per-channel median over the photos that see each texel, of (N, H, W, 3) ``colours`` and
    (N, H, W) ``seen``; 0 where none does.  ``np.nanmedian``'s result (tested) by one sort along the
    photos: numpy's nanmedian goes through masked arrays and took three times as long."""
    ranked = np.sort(np.where(seen[..., None], colours, np.inf), axis=0)  # the unseen sort last
    count = np.broadcast_to(seen.sum(0)[..., None], colours.shape[1:])
    low = np.take_along_axis(ranked, np.maximum((count - 1) // 2, 0)[None], 0)[0]
    high = np.take_along_axis(ranked, (count // 2)[None], 0)[0]  # where nobody sees: inf, replaced below
    return np.where(count > 0, 0.5 * (low + high), 0.0).astype(colours.dtype)


def _sharpen(weight: np.ndarray) -> np.ndarray:
    """weight ** DETAIL_POWER; the default 2 as a product, several times faster than ``**``."""
    return weight * weight if DETAIL_POWER == 2 else np.power(weight, np.float32(DETAIL_POWER))


class Blender:
    """Photos are added one at a time; :meth:`result` gives weighted-mean low frequencies + best-facing
    detail (the module docstring).  The detail of each photo is its colours minus its own low-pass; the
    low-passes are computed and mixed at 1 / ``_factor`` of the size, so a photo costs a handful of
    full-size passes."""

    def __init__(self, size: int):
        self.size = size
        self.sigma = max(1.0, LOW_PASS_FRACTION * size)
        self.factor = _factor(size, self.sigma)
        self.total = np.zeros((size, size), np.float32)
        self.mean = np.zeros((size, size, 3), np.float32)  # sum of w * a
        self.sharp_total = np.full((size, size), 1e-30, np.float32)
        self.sharp = np.zeros((size, size, 3), np.float32)  # sum of w^p * a (p = DETAIL_POWER)
        small = size // self.factor
        self.low_total = np.full((small, small), 1e-30, np.float32)
        self.low = np.zeros((small, small, 3), np.float32)  # sum of w^p * low-pass(a), small

    def add(self, albedo: np.ndarray, weight: np.ndarray) -> None:
        weighted = cv2.multiply(albedo, _channels(weight))
        self.mean += weighted
        self.total += weight
        sharp = _sharpen(weight)
        self.sharp_total += sharp
        cv2.accumulateProduct(albedo, _channels(sharp), self.sharp)
        sigma = self.sigma / self.factor
        num = _blur(_shrink(weighted, self.factor), sigma)
        den = np.maximum(_blur(_shrink(weight, self.factor), sigma), 1e-8)
        sharp_small = _shrink(sharp, self.factor)
        self.low += num * (sharp_small / den)[..., None]
        self.low_total += sharp_small

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        """(albedo (T, T, 3) in [0, 1], total weight (T, T))."""
        sigma = self.sigma / self.factor
        num = _blur(_shrink(self.mean, self.factor), sigma)
        den = np.maximum(_blur(_shrink(self.total, self.factor), sigma), 1e-8)
        base = num / den[..., None] - self.low / self.low_total[..., None]
        out = cv2.divide(self.sharp, _channels(self.sharp_total))
        out += _grow(np.ascontiguousarray(base, dtype=np.float32), self.size)
        np.clip(out, 0.0, 1.0, out=out)
        return out, self.total


def blend(albedos: list[np.ndarray], weights: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(albedo (T, T, 3), total weight (T, T)): weighted-mean low frequencies + best-facing detail."""
    blender = Blender(albedos[0].shape[0])
    for a, w in zip(albedos, weights, strict=True):
        blender.add(np.ascontiguousarray(a, dtype=np.float32), np.ascontiguousarray(w, dtype=np.float32))
    return blender.result()


def coverage(total: np.ndarray) -> np.ndarray:
    """How fully each texel is seen, in [0, 1]: the total weight against ``FULL_WEIGHT`` (one photo
    facing the texel within about 55 deg), feathered so that the seams with the completed parts do not
    show."""
    alpha = np.minimum(total * np.float32(1.0 / FULL_WEIGHT), 1.0).astype(np.float32)
    np.maximum(alpha, 0.0, out=alpha)
    sigma = max(1.0, FEATHER_FRACTION * total.shape[0])
    feathered = cv2.GaussianBlur(alpha, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)
    return np.minimum(alpha, feathered)


def _clip01(values: np.ndarray) -> np.ndarray:
    np.maximum(values, 0.0, out=values)
    return np.minimum(values, 1.0, out=values)


def colour_match(source: np.ndarray, target_sum: np.ndarray, target_weight: np.ndarray,
                 weight: np.ndarray) -> np.ndarray:
    """``source`` times the per-channel gain that matches it to the target colours ``target_sum`` /
    ``target_weight`` (a weighted sum and its weights) where ``weight`` is high.  The sums are taken at
    a quarter of the size: the gain is a global statistic."""
    s, t, tw, wt = (_shrink(np.ascontiguousarray(a), 4) for a in (source, target_sum, target_weight, weight))
    if float(wt.sum()) <= 1e-6:
        return source
    wt = (wt / np.maximum(tw, 1e-6)).ravel()  # weights of the target's colours, already weighted by tw
    num = np.einsum("i,ij->j", wt, t.reshape(-1, 3).astype(np.float64))  # not BLAS: see gains
    den = np.maximum(np.einsum("i,ij->j", wt * tw.ravel(), s.reshape(-1, 3).astype(np.float64)), 1e-6)
    gain = np.clip(num / den, *GAIN_RANGE)
    return _clip01(cv2.multiply(source, (*gain, 0.0)))


def complete(albedo: np.ndarray, alpha: np.ndarray, fallback: np.ndarray, region: np.ndarray):
    """Fill unseen texels by symmetry, then by the colour-matched ``fallback``; push colours out past
    ``region`` (T, T) in [0, 1].  Returns (albedo, coverage by photos or their mirror image)."""
    from_mirror = (1 - alpha) * alpha[:, ::-1]
    alpha_total = alpha + from_mirror
    known = cv2.multiply(albedo, _channels(alpha))
    cv2.accumulateProduct(cv2.flip(albedo, 1), _channels(from_mirror), known)  # weighted by alpha_total
    fallback = colour_match(fallback, known, alpha_total, alpha_total * region)
    cv2.accumulateProduct(fallback, _channels(1 - alpha_total), known)
    out = fill_outside_region(known, region)
    return _clip01(out), alpha_total.astype(np.float32)


def fill_outside_region(values: np.ndarray, region: np.ndarray) -> np.ndarray:
    """``values`` inside ``region`` (soft, [0, 1]); outside it a push-pull extension of them, computed at
    a quarter of the size (it only has to be smooth)."""
    h, w = region.shape
    inside = cv2.multiply(values, _channels(region))
    weighted = _shrink(inside, 4)
    weight = _shrink(region, 4)
    mean = weighted / np.maximum(weight, 1e-6)[..., None]
    coarse = push_pull_fill(mean, np.minimum(weight * 2.0, 1.0))
    up = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_LINEAR)
    cv2.accumulateProduct(up, _channels(1 - region), inside)
    return inside


MAX_SHIFT_FRACTION = 0.03  # an alignment shift larger than this share of the texture is not trusted
MIN_RESPONSE = 0.05  # nor one whose phase-correlation peak is weaker than this


def uv_shift(reference: np.ndarray, ref_weight: np.ndarray, albedo: np.ndarray, weight: np.ndarray):
    """(dx, dy) in texels of this grid such that ``albedo`` at uv + (dx, dy) lines up with
    ``reference`` at uv (phase correlation of the luminance over the texels both see, windowed);
    (0, 0) when the peak is weak or the shift implausibly large.  Against ghosting: the views are
    predicted, and a small error places a photo's features a few texels off the others'."""
    both = np.minimum(weight, ref_weight)
    if float(both.sum()) <= 1e-6:
        return 0.0, 0.0
    mask = cv2.GaussianBlur((both > 0).astype(np.float32), (0, 0), 2.0) * cv2.createHanningWindow(
        both.shape[::-1], cv2.CV_32F)

    def prepared(image):
        lum = cv2.cvtColor(np.ascontiguousarray(image, dtype=np.float32), cv2.COLOR_RGB2GRAY)
        lum = lum - float((lum * mask).sum() / max(float(mask.sum()), 1e-6))
        return np.ascontiguousarray(lum * mask, dtype=np.float64)

    target = prepared(reference)
    (dx, dy), response = cv2.phaseCorrelate(target, prepared(albedo))
    if response < MIN_RESPONSE or np.hypot(dx, dy) > MAX_SHIFT_FRACTION * both.shape[0]:
        return 0.0, 0.0
    # The peak's sub-texel centroid is biased towards 0: one more round on the shifted photo.
    (rx, ry), _ = cv2.phaseCorrelate(target, prepared(translate(albedo, dx, dy)))
    return float(dx + rx), float(dy + ry)


def translate(image: np.ndarray, dx: float, dy: float, border=cv2.BORDER_REPLICATE) -> np.ndarray:
    """``image`` at (x + dx, y + dy): the content moves by (-dx, -dy)."""
    m = np.float32([[1, 0, dx], [0, 1, dy]])
    return cv2.warpAffine(image, m, image.shape[1::-1], flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=border)
