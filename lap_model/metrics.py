"""Evaluation metrics, following Unsup3D's protocol (Wu et al. 2020, ``unsup3d/model.py`` and
``unsup3d/utils.py``), which LAP reports (paper section 5):

* SIDE, the scale-invariant depth error of Eigen et al. (2014) on log depth, per image;
  tables give it in units of :data:`SIDE_TABLE_UNIT` (x 1e-2).
* MAD, the mean angle (degrees) between the normals of the predicted and true depth, per image.
* Both are taken over the ground truth's face mask eroded by one pixel (:func:`evaluation_mask`),
  optionally intersected with the prediction's own eroded mask, as Unsup3D does.
* SSIM (Gaussian window 11, sigma 1.5, as scikit-image with ``gaussian_weights=True``) and PSNR on
  images in [0, 1], over the face region when a mask is given.

Depth maps are (B, H, W) with NaN where there is no face; masks are (B, H, W) bool (or 0/1).
The camera is the pinhole of :mod:`lap_model.camera`: ``f = (S - 1) / (2 tan(fov / 2))``,
``c = (S - 1) / 2``, a pixel (u, v) at depth z is ``((u - c) / f * z, (v - c) / f * z, z)``.
"""

from __future__ import annotations

from collections.abc import Iterable

import torch
import torch.nn.functional as F

from .camera import focal_length, principal_point

SIDE_TABLE_UNIT = 1e-2  # tables report SIDE / SIDE_TABLE_UNIT
SSIM_WINDOW = 11
SSIM_SIGMA = 1.5
SSIM_K1, SSIM_K2 = 0.01, 0.03


# ---------------------------------------------------------------------------------------------------
# Masks


def _as_bool_mask(mask: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """``mask`` as a bool tensor of ``like``'s shape (B, H, W); ValueError on a shape mismatch."""
    if mask.shape != like.shape:
        raise ValueError(f"mask shape {tuple(mask.shape)} does not match {tuple(like.shape)}")
    return mask.bool() if mask.dtype != torch.bool else mask


def erode_mask(mask: torch.Tensor, pixels: int = 1) -> torch.Tensor:
    """Binary erosion by a (2p+1) x (2p+1) square, outside the image counted as background.

    This is Unsup3D's ``avg_pool2d(mask, 3, stride=1, padding=1) > 0.99`` for ``pixels=1``: a pixel
    stays only when its whole 3x3 neighbourhood (zero-padded) is inside the mask.

    mask: (B, H, W) or (H, W), bool or 0/1.  Returns bool of the same shape.
    """
    if pixels < 0:
        raise ValueError(f"erosion pixels must be >= 0, not {pixels}")
    m = mask.bool()
    if pixels == 0:
        return m
    squeeze = m.dim() == 2
    x = m[None] if squeeze else m
    if x.dim() != 3:
        raise ValueError(f"mask must be (B, H, W) or (H, W), not {tuple(mask.shape)}")
    k = 2 * pixels + 1
    # Erosion = not dilation of the complement; padding the complement with 1 treats outside as background.
    outside = F.pad((~x).float()[:, None], (pixels,) * 4, value=1.0)
    out = F.max_pool2d(outside, k, stride=1)[:, 0] < 0.5
    return out[0] if squeeze else out


def evaluation_mask(
    gt_depth: torch.Tensor, pred_mask: torch.Tensor | None = None, pixels: int = 1
) -> torch.Tensor:
    """Where both metrics are taken: finite ground truth eroded by ``pixels``; when ``pred_mask``
    (where the prediction covers the image) is given, it is eroded too and intersected.

    gt_depth: (B, H, W), NaN (or inf) outside the face.  Returns (B, H, W) bool.
    """
    m = erode_mask(torch.isfinite(gt_depth), pixels)
    if pred_mask is not None:
        m = m & erode_mask(_as_bool_mask(pred_mask, gt_depth), pixels)
    return m


def _check_nonempty(mask: torch.Tensor, what: str) -> None:
    """ValueError naming the images whose mask (B, H, W) is empty."""
    empty = (~mask.flatten(1).any(1)).nonzero().flatten().tolist()
    if empty:
        raise ValueError(f"{what}: the evaluation mask is empty for image(s) {empty}")


def _masked_mean(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean of x (B, H, W) over mask (B, H, W) bool, per image -> (B,).  NaN outside the mask is ignored."""
    x = torch.where(mask, x, torch.zeros((), dtype=x.dtype, device=x.device))
    return x.flatten(1).sum(1) / mask.flatten(1).sum(1).to(x.dtype)


# ---------------------------------------------------------------------------------------------------
# Depth and normals


def side(pred_depth: torch.Tensor, gt_depth: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Scale-invariant depth error per image: with d = log(pred) - log(gt) over the mask,
    ``sqrt(mean(d^2) - mean(d)^2)`` (computed as the root of the mean squared deviation of d).

    pred_depth, gt_depth: (B, H, W), positive inside the mask (NaN allowed outside).
    mask: (B, H, W) bool, usually :func:`evaluation_mask`.  Returns (B,), in depth-log units
    (divide by :data:`SIDE_TABLE_UNIT` for tables).
    """
    if pred_depth.shape != gt_depth.shape or pred_depth.dim() != 3:
        raise ValueError(
            f"depths must both be (B, H, W); got {tuple(pred_depth.shape)} and {tuple(gt_depth.shape)}"
        )
    mask = _as_bool_mask(mask, gt_depth)
    _check_nonempty(mask, "side")
    for name, d in (("pred_depth", pred_depth), ("gt_depth", gt_depth)):
        inside = d[mask]
        if not (torch.isfinite(inside).all() and (inside > 0).all()):
            raise ValueError(f"side: {name} must be finite and > 0 inside the mask")
    d = torch.log(pred_depth) - torch.log(gt_depth)
    mean = _masked_mean(d, mask)
    var = _masked_mean((d - mean[:, None, None]) ** 2, mask)
    return var.sqrt()


def depth_to_points(depth: torch.Tensor, fov_deg: float) -> torch.Tensor:
    """Back-project depth (B, S, S) to camera-space points (B, S, S, 3) with the results.py pinhole."""
    if depth.dim() != 3 or depth.shape[1] != depth.shape[2]:
        raise ValueError(f"depth must be (B, S, S) (square), not {tuple(depth.shape)}")
    s = depth.shape[-1]
    f, c = focal_length(s, fov_deg), principal_point(s)
    idx = torch.arange(s, dtype=depth.dtype, device=depth.device)
    x = ((idx - c) / f)[None, None, :] * depth  # u runs along columns
    y = ((idx - c) / f)[None, :, None] * depth  # v runs along rows
    return torch.stack([x, y, depth], dim=-1)


def normals_from_depth(depth: torch.Tensor, fov_deg: float) -> torch.Tensor:
    """Unit normals (B, S, S, 3) of a depth map (B, S, S), as Unsup3D's ``get_normal_from_depth``:
    central differences of neighbouring points, tu = P[v, u+1] - P[v, u-1] and
    tv = P[v+1, u] - P[v-1, u], normal = tv x tu (so a surface facing the camera has negative z,
    the results.py convention).  The one-pixel border, where a neighbour is missing, and pixels
    next to NaN depth are NaN.
    """
    p = depth_to_points(depth, fov_deg)
    tu = p[:, 1:-1, 2:] - p[:, 1:-1, :-2]
    tv = p[:, 2:, 1:-1] - p[:, :-2, 1:-1]
    n = torch.linalg.cross(tv, tu, dim=-1)
    n = n / torch.linalg.vector_norm(n, dim=-1, keepdim=True)
    return F.pad(n.permute(0, 3, 1, 2), (1, 1, 1, 1), value=float("nan")).permute(0, 2, 3, 1)


def angle_map_deg(n1: torch.Tensor, n2: torch.Tensor) -> torch.Tensor:
    """Angle in degrees between unit normals (..., 3) -> (...), as Unsup3D's compute_angular_distance."""
    cos = (n1 * n2).sum(-1).clamp(-1.0, 1.0)
    return torch.rad2deg(torch.acos(cos))


def mad(pred_depth: torch.Tensor, gt_depth: torch.Tensor, mask: torch.Tensor, fov_deg: float) -> torch.Tensor:
    """Mean angle deviation per image (degrees) between the normals of the two depths over the mask.

    pred_depth, gt_depth: (B, S, S), both seen by the same pinhole of full field of view ``fov_deg``.
    mask: (B, S, S) bool, usually :func:`evaluation_mask`; every masked pixel must have a normal in
    both maps (all four neighbours finite, not on the image border), which a one-pixel erosion of
    the finite region guarantees.  Returns (B,).
    """
    if pred_depth.shape != gt_depth.shape:
        raise ValueError(
            f"depths must have one shape; got {tuple(pred_depth.shape)} and {tuple(gt_depth.shape)}"
        )
    mask = _as_bool_mask(mask, gt_depth)
    _check_nonempty(mask, "mad")
    n_pred = normals_from_depth(pred_depth, fov_deg)
    n_gt = normals_from_depth(gt_depth, fov_deg)
    for name, n in (("pred_depth", n_pred), ("gt_depth", n_gt)):
        if not torch.isfinite(n[mask]).all():
            raise ValueError(
                f"mad: {name} has no normal at some masked pixels (image border or a NaN "
                f"neighbour); erode the mask (see evaluation_mask)"
            )
    return _masked_mean(angle_map_deg(n_pred, n_gt), mask)


# ---------------------------------------------------------------------------------------------------
# Images


def _gaussian_kernel(window: int, sigma: float, dtype, device) -> torch.Tensor:
    """Normalised 1-D Gaussian (window,), as scipy.ndimage.gaussian_filter's."""
    r = (window - 1) // 2
    x = torch.arange(-r, r + 1, dtype=dtype, device=device)
    k = torch.exp(-0.5 * (x / sigma) ** 2)
    return k / k.sum()


def _symmetric_pad(x: torch.Tensor, r: int) -> torch.Tensor:
    """Pad (N, C, H, W) by r on each side with edge-repeating reflection (scipy 'reflect',
    numpy 'symmetric': d c b a | a b c d)."""
    if r > x.shape[-1] or r > x.shape[-2]:
        raise ValueError(f"images of {tuple(x.shape[-2:])} are smaller than the SSIM window radius {r}")
    x = torch.cat([x[..., :r].flip(-1), x, x[..., -r:].flip(-1)], dim=-1)
    return torch.cat([x[..., :r, :].flip(-2), x, x[..., -r:, :].flip(-2)], dim=-2)


def _gaussian_filter(x: torch.Tensor, window: int, sigma: float) -> torch.Tensor:
    """Separable Gaussian filter of (N, C, H, W), same size out, symmetric borders."""
    c = x.shape[1]
    k = _gaussian_kernel(window, sigma, x.dtype, x.device)
    r = (window - 1) // 2
    x = _symmetric_pad(x, r)
    x = F.conv2d(x, k.view(1, 1, 1, -1).expand(c, 1, 1, window), groups=c)
    return F.conv2d(x, k.view(1, 1, -1, 1).expand(c, 1, window, 1), groups=c)


def _check_images(img1: torch.Tensor, img2: torch.Tensor, what: str) -> None:
    """ValueError unless both images are (B, C, H, W) of one shape."""
    if img1.shape != img2.shape or img1.dim() != 4:
        raise ValueError(
            f"{what}: images must both be (B, C, H, W); got {tuple(img1.shape)} and {tuple(img2.shape)}"
        )


def ssim_map(img1: torch.Tensor, img2: torch.Tensor, data_range: float = 1.0) -> torch.Tensor:
    """Per-pixel SSIM (B, H, W), averaged over channels, of images (B, C, H, W).

    Gaussian window 11, sigma 1.5, population covariances, C1 = (0.01 R)^2, C2 = (0.03 R)^2; the
    same map as scikit-image's ``structural_similarity(..., gaussian_weights=True, sigma=1.5,
    use_sample_covariance=False, full=True)`` per channel (borders by symmetric reflection).
    Computed in float64.
    """
    _check_images(img1, img2, "ssim")
    x, y = img1.double(), img2.double()
    b, c = x.shape[:2]
    stacked = torch.cat([x, y, x * x, y * y, x * y], dim=1)
    mu_x, mu_y, xx, yy, xy = _gaussian_filter(stacked, SSIM_WINDOW, SSIM_SIGMA).split(c, dim=1)
    vx, vy, vxy = xx - mu_x**2, yy - mu_y**2, xy - mu_x * mu_y
    c1, c2 = (SSIM_K1 * data_range) ** 2, (SSIM_K2 * data_range) ** 2
    s = ((2 * mu_x * mu_y + c1) * (2 * vxy + c2)) / ((mu_x**2 + mu_y**2 + c1) * (vx + vy + c2))
    return s.mean(1)


def ssim(
    img1: torch.Tensor, img2: torch.Tensor, mask: torch.Tensor | None = None, data_range: float = 1.0
) -> torch.Tensor:
    """Mean SSIM per image (B,) of images (B, 3, H, W) in [0, data_range].

    The map of :func:`ssim_map` is averaged over the pixels at least 5 (the window radius) from the
    border, as scikit-image does, and, when ``mask`` (B, H, W) is given, over the mask's pixels
    among them (the face region).  Without a mask the value equals scikit-image's.
    """
    s = ssim_map(img1, img2, data_range)
    r = (SSIM_WINDOW - 1) // 2
    region = torch.zeros_like(s, dtype=torch.bool)
    region[:, r:-r, r:-r] = True
    if mask is not None:
        region = region & _as_bool_mask(mask, s)
    _check_nonempty(region, "ssim")
    return _masked_mean(s, region).to(img1.dtype)


def psnr(
    img1: torch.Tensor, img2: torch.Tensor, mask: torch.Tensor | None = None, data_range: float = 1.0
) -> torch.Tensor:
    """Peak signal-to-noise ratio per image (B,) in dB: 10 log10(R^2 / MSE), the MSE over all
    channels and over the mask (B, H, W) when given.  Identical images give +inf.
    """
    _check_images(img1, img2, "psnr")
    se = ((img1.double() - img2.double()) ** 2).mean(1)
    region = torch.ones_like(se, dtype=torch.bool) if mask is None else _as_bool_mask(mask, se)
    _check_nonempty(region, "psnr")
    mse = _masked_mean(se, region)
    return (10.0 * torch.log10(data_range**2 / mse)).to(img1.dtype)


# ---------------------------------------------------------------------------------------------------
# Tables


def summarize(values: torch.Tensor | Iterable[float]) -> tuple[float, float]:
    """(mean, std) of per-image scores, std with Bessel's correction as Unsup3D's ``torch.std``
    (NaN for a single value).  ValueError on no values or on a non-finite one."""
    v = torch.as_tensor(values if isinstance(values, torch.Tensor) else list(values), dtype=torch.float64)
    v = v.flatten()
    if v.numel() == 0:
        raise ValueError("summarize: no values")
    bad = int((~torch.isfinite(v)).sum())
    if bad:
        raise ValueError(f"summarize: {bad} of {v.numel()} values are not finite")
    std = float(v.std()) if v.numel() > 1 else float("nan")
    return float(v.mean()), std


def network_input(image) -> torch.Tensor:
    """The protocol's input of one photo: (H, W, 3) in [0, 1] -> (3, 64, 64) in [-1, 1], resized as
    training resizes (bilinear, antialiased)."""
    import numpy as np

    t = torch.from_numpy(np.ascontiguousarray(image, dtype=np.float32)).permute(2, 0, 1)[None]
    if t.shape[-1] != 64:
        t = F.interpolate(t, size=(64, 64), mode="bilinear", align_corners=False, antialias=True)
    return t[0] * 2 - 1
