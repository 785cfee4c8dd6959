"""Losses of LAP: equation 3 (confidence-calibrated L1) and its flipped form, equation 5 (the relaxed
consistency loss), and a structural term standing in for Unsup3D's VGG perceptual loss.

Why a structural term: no VGG weights can be downloaded here, and a VGG16-to-relu3_3 pass costs
about 0.76 GMAC per 64 px image (several seconds a training step on a 2-core CPU).  The structural
term uses a per-pixel SSIM dissimilarity map (no weights, ~1 % of a step), calibrated by the
structural confidence map exactly as Unsup3D calibrates its perceptual term.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from .config import LossConfig

SQRT2 = math.sqrt(2.0)


def calibrated_l1(recon, image, sigma, mask=None, eps: float = 1e-7):
    """Equation 3.  recon, image (B, C, H, W); sigma (B, 1, H, W) > 0; mask (B, 1, H, W) or None.

    L = 1/|Omega| * sum over the mask (pixels and channels) of ln(sqrt(2) sigma) + sqrt(2) |I^ - I| / sigma
    which is -1/|Omega| sum ln( 1/(sqrt2 sigma) exp(-sqrt2 |I^ - I| / sigma) ).
    """
    sigma = sigma + eps
    per = torch.log(SQRT2 * sigma) + SQRT2 * (recon - image).abs() / sigma
    if mask is None:
        return per.mean()
    mask = mask.to(per.dtype).expand_as(per)
    return (per * mask).sum() / mask.sum().clamp_min(1.0)


def relaxed_consistency(recon, image, sigma, relaxed_mask, valid=None, eps: float = 1e-7):
    """Equation 5.  relaxed_mask M_re (B, 1, H, W): face 1, background 0, eyes/brows/mouth 0.3.

    L = 1/|M_re| * sum of ln(sqrt(2) sigma) + sqrt(2) |M_re (I^ - I)| / sigma, the sum taken over the
    valid pixels (and channels) and |M_re| the sum of M_re over the same elements.
    """
    sigma = sigma + eps
    m = relaxed_mask.to(recon.dtype).expand_as(recon)
    per = torch.log(SQRT2 * sigma) + SQRT2 * (m * (recon - image)).abs() / sigma
    v = torch.ones_like(per) if valid is None else valid.to(per.dtype).expand_as(per)
    return (per * v).sum() / (m * v).sum().clamp_min(1.0)


def relaxed_mask_from_regions(regions: torch.Tensor, region_weight: float) -> torch.Tensor:
    """Region labels (B, H, W) uint8: 0 background, 1 face, 2 eyes, 3 brows, 4 mouth -> M_re (B, 1, H, W)."""
    m = torch.zeros(regions.shape, dtype=torch.float32, device=regions.device)
    m = torch.where(regions == 1, torch.ones_like(m), m)
    m = torch.where(regions >= 2, torch.full_like(m, region_weight), m)
    return m[:, None]


def _gaussian_window(size: int, sigma: float, device, dtype) -> torch.Tensor:
    x = torch.arange(size, device=device, dtype=dtype) - (size - 1) / 2
    g = torch.exp(-(x**2) / (2 * sigma**2))
    g = g / g.sum()
    return (g[:, None] * g[None, :])[None, None]


def dssim_map(a: torch.Tensor, b: torch.Tensor, window: int = 7, sigma: float = 1.5) -> torch.Tensor:
    """Per-pixel structural dissimilarity (1 - SSIM) / 2 of images in [-1, 1].  (B, C, H, W) -> (B, 1, H, W)."""  # noqa: E501
    a = a / 2 + 0.5
    b = b / 2 + 0.5
    c = a.shape[1]
    w = _gaussian_window(window, sigma, a.device, a.dtype).expand(c, 1, window, window)
    pad = window // 2
    blur = lambda x: F.conv2d(F.pad(x, (pad,) * 4, mode="replicate"), w, groups=c)  # noqa: E731
    mu_a, mu_b = blur(a), blur(b)
    var_a = blur(a * a) - mu_a**2
    var_b = blur(b * b) - mu_b**2
    cov = blur(a * b) - mu_a * mu_b
    c1, c2 = 0.01**2, 0.03**2
    ssim = ((2 * mu_a * mu_b + c1) * (2 * cov + c2)) / ((mu_a**2 + mu_b**2 + c1) * (var_a + var_b + c2))
    return ((1 - ssim) / 2).mean(1, keepdim=True)


def structural_term(recon, image, sigma, valid, cfg: LossConfig):
    """Unsup3D's calibrated perceptual form  e / (2 sigma^2) + ln sigma  at 1/4 resolution.

    recon, image (B, 3, H, W); sigma (B, 1, H/4, W/4); valid (B, 1, H, W) bool.
    e is the pooled DSSIM map.
    """
    err = F.avg_pool2d(dssim_map(recon, image), 4)
    valid_small = -F.max_pool2d(-valid.to(err.dtype), 4)  # a cell counts only if all its pixels are valid
    per = err / (2 * sigma**2 + cfg.eps) + torch.log(sigma + cfg.eps)
    return (per * valid_small).sum() / valid_small.sum().clamp_min(1.0)


def _branch_losses(recon, recon_flip, image, conf, conf_struct, valid, relaxed, cfg: LossConfig):
    """Eq. 3 or eq. 5 for the plain and flipped branches, plus the structural term.  All (M, ...) flat."""
    valid = valid[:, None]
    if relaxed is not None:
        photo = relaxed_consistency(recon, image, conf[:, :1], relaxed, valid, cfg.eps)
        photo_flip = relaxed_consistency(recon_flip, image, conf[:, 1:], relaxed, valid, cfg.eps)
    else:
        photo = calibrated_l1(recon, image, conf[:, :1], valid, cfg.eps)
        photo_flip = calibrated_l1(recon_flip, image, conf[:, 1:], valid, cfg.eps)
    terms = {"photo": photo, "photo_flip": photo_flip}
    if cfg.perceptual_weight > 0:
        terms["struct"] = structural_term(recon, image, conf_struct[:, :1], valid, cfg)
        terms["struct_flip"] = structural_term(recon_flip, image, conf_struct[:, 1:], valid, cfg)
    return terms


def _weighted_sum(terms: dict, cfg: LossConfig) -> torch.Tensor:
    total = terms["photo"] + cfg.flip_weight * terms["photo_flip"]
    if "struct" in terms:
        total = total + cfg.perceptual_weight * (terms["struct"] + cfg.flip_weight * terms["struct_flip"])
    return total


def aggregation_loss(out, photos, set_mask, cfg: LossConfig, regions=None):
    """Stage 1: every photo of the set rebuilt from (a_c, d_c); eq. 5 where region labels exist.

    photos (B, N, 3, S, S); set_mask (B, N); regions (B, N, S, S) or None.  Returns (total, terms).
    """
    keep = set_mask.flatten()
    flat = lambda x: x.flatten(0, 1)[keep]  # noqa: E731
    relaxed = None  # without labels, or in the "w/o RCL" ablation: plain eq. 3
    if regions is not None and cfg.use_relaxed:
        relaxed = relaxed_mask_from_regions(flat(regions), cfg.relaxed_region_weight)
    terms = _branch_losses(
        flat(out.recon),
        flat(out.recon_flip),
        flat(photos),
        flat(out.conf),
        flat(out.conf_struct),
        flat(out.recon_mask),
        relaxed,
        cfg,
    )
    return _weighted_sum(terms, cfg), terms


def personalization_loss(out, target, cfg: LossConfig, face=None):
    """Stage 2: eq. 3 and its flipped form on the target rebuilt from (a_t, d_t).  target (B, 3, R, R).

    ``face`` (B, R, R) bool restricts eq. 3 to the face.  Why: stage 1 (eq. 5, M_re = 0 on the
    background) never explains the background, and its confidence net learns sigma -> 0 there, so an
    unmasked eq. 3 in stage 2 would be dominated by background pixels divided by that tiny sigma.
    """
    valid = out.target_mask if face is None else out.target_mask & face
    terms = _branch_losses(
        out.target_recon,
        out.target_recon_flip,
        target,
        out.target_conf,
        out.target_conf_struct,
        valid,
        None,
        cfg,
    )
    return _weighted_sum(terms, cfg), terms


def depth_supervision(out, gt_canonical_depth: torch.Tensor, half_range: float = 0.1) -> torch.Tensor:
    """Documented deviation: L1 between d_c and the synthetic ground-truth canonical depth where it is
    finite, in normalised units (divided by half the depth range, so 1 = the whole half-range).

    gt (B, S, S) with NaN outside the face.
    """
    finite = torch.isfinite(gt_canonical_depth)
    gt = torch.nan_to_num(gt_canonical_depth, nan=0.0)
    err = (out.canon_depth - gt).abs() / half_range
    return (err * finite).sum() / finite.sum().clamp_min(1)


def view_depth_supervision(out, gt_view_depth: torch.Tensor, fov_deg: float):
    """Documented deviation (docs/training.md): the target's depth in its own view against the photo's
    ground truth, on what SIDE and MAD score.

    gt_view_depth (B, S, S), NaN off the face.  Returns (scale-invariant L1 of log depth in SIDE's
    1e-2 units, mean 1 - cos of the normals), both over the pixels both cover, eroded by one.
    """
    return view_depth_errors(out.target_view_depth, out.target_mask, gt_view_depth, fov_deg)


def view_depth_errors(pred: torch.Tensor, cover: torch.Tensor, gt_view_depth: torch.Tensor, fov_deg: float):
    """(scale-invariant L1 of log depth in 1e-2 units, mean 1 - cos of the normals) of depths ``pred``
    (B, R, R) seen in a photo's view, ``cover`` (B, R, R) bool, against ``gt_view_depth`` (B, S, S)
    (NaN off the face), over the pixels both cover, eroded by one; means over the batch."""
    from .metrics import erode_mask, normals_from_depth

    size = gt_view_depth.shape[-1]
    if pred.shape[-1] != size:
        pred = F.interpolate(pred[:, None], size=(size, size), mode="bilinear", align_corners=False)[:, 0]
        cover = F.interpolate(cover[:, None].float(), size=(size, size), mode="nearest")[:, 0] > 0.5
    mask = erode_mask(torch.isfinite(gt_view_depth) & cover, 1)
    count = mask.flatten(1).sum(1).clamp_min(1)
    gt = torch.nan_to_num(gt_view_depth, nan=1.0)
    d = torch.where(mask, torch.log(pred.clamp_min(1e-3)) - torch.log(gt), torch.zeros_like(gt))
    mean = d.flatten(1).sum(1) / count
    si = ((d - mean[:, None, None]).abs() * mask).flatten(1).sum(1) / count
    n_pred = torch.nan_to_num(normals_from_depth(pred, fov_deg))
    n_gt = torch.nan_to_num(normals_from_depth(gt, fov_deg))
    cos = (n_pred * n_gt).sum(-1)
    normal = ((1 - cos) * mask).flatten(1).sum(1) / count
    return si.mean() / 1e-2, normal.mean()


VIEW_ANGLE_UNIT_DEG = 10.0  # view_supervision counts an angle error in tens of degrees
VIEW_SHIFT_UNIT = 0.01  # and a shift in hundredths of the model's units (about 1 % of the frame)


def view_supervision(out, poses: torch.Tensor, translations: torch.Tensor, set_mask: torch.Tensor,
                     rotation_range_deg: float, xy_range: float) -> torch.Tensor:  # fmt: skip
    """Documented deviation (docs/training.md): every photo's predicted view against its true pose.

    poses (B, N, 3) degrees (pitch, yaw, roll), translations (B, N, 3) (z unused: the model has no z
    translation), set_mask (B, N).  Returns the mean over valid photos of the mean absolute angle error
    in ``VIEW_ANGLE_UNIT_DEG`` plus the mean absolute x, y shift error in ``VIEW_SHIFT_UNIT``.
    """
    angles = out.view[..., :3] * rotation_range_deg
    shift = out.view[..., 3:5] * xy_range
    angle_error = (angles - poses).abs().mean(-1) / VIEW_ANGLE_UNIT_DEG
    shift_error = (shift - translations[..., :2]).abs().mean(-1) / VIEW_SHIFT_UNIT
    valid = set_mask.to(angles.dtype)
    return ((angle_error + shift_error) * valid).sum() / valid.sum().clamp_min(1)
