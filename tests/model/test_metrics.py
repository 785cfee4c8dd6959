"""Tests of lap_model.metrics against hand computations, analytic planes and scikit-image."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from skimage.metrics import peak_signal_noise_ratio, structural_similarity

from lap_model import metrics as M
from lap_model.camera import focal_length

FOV = 10.0


def _face_depth(s=32, seed=0) -> torch.Tensor:
    """A bumpy depth (1, s, s) around 1.0, NaN outside a centred disc."""
    g = torch.Generator().manual_seed(seed)
    v, u = torch.meshgrid(
        torch.arange(s, dtype=torch.float64), torch.arange(s, dtype=torch.float64), indexing="ij"
    )
    c = (s - 1) / 2
    r2 = ((u - c) ** 2 + (v - c) ** 2) / (s / 2) ** 2
    d = 1.0 - 0.05 * torch.exp(-3 * r2) + 0.002 * torch.randn(s, s, generator=g, dtype=torch.float64)
    d[r2 > 0.8] = float("nan")
    return d[None]


def _plane_depth(s: int, a: float, b: float, z0: float = 1.0) -> torch.Tensor:
    """Depth (1, s, s) of the plane z = z0 + a x + b y seen by the results.py pinhole."""
    f, c = focal_length(s, FOV), (s - 1) / 2
    idx = torch.arange(s, dtype=torch.float64)
    return (z0 / (1 - a * (idx[None, :] - c) / f - b * (idx[:, None] - c) / f))[None]


# --------------------------------------------------------------------------------------------- masks


def test_erode_square_shrinks_one_pixel_per_side():
    m = torch.zeros(1, 10, 10, dtype=torch.bool)
    m[0, 2:8, 3:9] = True
    e = M.erode_mask(m)
    expect = torch.zeros_like(m)
    expect[0, 3:7, 4:8] = True
    assert torch.equal(e, expect)
    e2 = M.erode_mask(m, pixels=2)
    expect2 = torch.zeros_like(m)
    expect2[0, 4:6, 5:7] = True
    assert torch.equal(e2, expect2)
    assert torch.equal(M.erode_mask(m[0]), expect[0])  # (H, W) input


def test_erode_matches_unsup3d_avg_pool_and_treats_outside_as_background():
    g = torch.Generator().manual_seed(1)
    m = torch.rand(3, 16, 16, generator=g) > 0.2
    unsup3d = F.avg_pool2d(m.float()[:, None], 3, stride=1, padding=1)[:, 0] > 0.99
    assert torch.equal(M.erode_mask(m), unsup3d)
    full = M.erode_mask(torch.ones(1, 5, 5, dtype=torch.bool))
    assert full.sum() == 9 and not full[0, 0].any() and not full[0, :, -1].any()


def test_evaluation_mask_is_eroded_finite_gt_and_pred():
    gt = _face_depth()
    m = M.evaluation_mask(gt)
    assert torch.equal(m, M.erode_mask(torch.isfinite(gt)))
    assert m.sum() < torch.isfinite(gt).sum() and m.sum() > 0
    pred_mask = torch.zeros_like(m)
    pred_mask[:, :, :16] = True
    both = M.evaluation_mask(gt, pred_mask)
    assert torch.equal(both, m & M.erode_mask(pred_mask))
    assert not both[:, :, 15:].any()


# ---------------------------------------------------------------------------------------------- SIDE


def test_side_hand_computation_with_nan_outside_mask():
    gt = torch.tensor([[[1.0, 2.0], [0.5, 1.5]]], dtype=torch.float64)
    d = torch.tensor([[[0.1, -0.2], [0.4, 0.0]]], dtype=torch.float64)
    pred = gt * torch.exp(d)
    pred[0, 1, 1] = float("nan")
    mask = torch.tensor([[[True, True], [True, False]]])
    # d over the mask = 0.1, -0.2, 0.4: mean(d^2) = 0.07, mean(d)^2 = 0.01.
    got = M.side(pred, gt, mask)
    assert got.shape == (1,)
    assert got.item() == pytest.approx(math.sqrt(0.07 - 0.01), abs=1e-12)


def test_side_is_scale_invariant_and_positive_otherwise():
    gt = torch.cat([_face_depth(seed=0), _face_depth(seed=1)])
    mask = M.evaluation_mask(gt)
    scales = torch.tensor([1.0, 3.7], dtype=torch.float64)[:, None, None]
    assert torch.allclose(M.side(gt * scales, gt, mask), torch.zeros(2, dtype=torch.float64), atol=1e-7)
    other = torch.cat([_face_depth(seed=2), _face_depth(seed=3)])
    err = M.side(other, gt, mask)
    assert (err > 1e-4).all()
    # the Unsup3D formula, with the NaNs outside the mask zeroed
    dd = torch.where(mask, other.log() - gt.log(), torch.zeros(()))
    n = mask.flatten(1).sum(1)
    ref = ((dd**2).flatten(1).sum(1) / n - (dd.flatten(1).sum(1) / n) ** 2).sqrt()
    assert torch.allclose(err, ref, atol=1e-9)


def test_side_refuses_empty_mask_and_bad_depth():
    gt = _face_depth()
    with pytest.raises(ValueError, match="empty"):
        M.side(gt, gt, torch.zeros_like(gt, dtype=torch.bool))
    with pytest.raises(ValueError, match="finite and > 0"):
        M.side(gt, gt, torch.isfinite(gt) | True)
    neg = gt.clone()
    neg[0, 16, 16] = -1.0
    with pytest.raises(ValueError, match="pred_depth"):
        M.side(neg, gt, M.evaluation_mask(gt))


# ----------------------------------------------------------------------------------------------- MAD


def test_normals_of_frontal_plane_face_the_camera():
    n = M.normals_from_depth(torch.full((1, 8, 8), 1.0, dtype=torch.float64), FOV)
    assert torch.allclose(n[0, 1:-1, 1:-1], torch.tensor([0.0, 0.0, -1.0], dtype=torch.float64))
    assert torch.isnan(n[0, 0]).all() and torch.isnan(n[0, :, -1]).all()


def test_mad_zero_for_identical_depths():
    gt = _face_depth()
    assert M.mad(gt.clone(), gt, M.evaluation_mask(gt), FOV).item() == pytest.approx(0.0, abs=1e-5)


@pytest.mark.parametrize(("a", "b"), [(0.5, 0.0), (0.0, -0.8), (0.5, 0.3)])
def test_mad_tilted_plane_vs_frontal_plane_is_the_analytic_angle(a, b):
    s = 24
    tilted = _plane_depth(s, a, b)
    frontal = torch.full_like(tilted, 1.0)
    mask = M.evaluation_mask(frontal)
    # normals (a, b, -1) and (0, 0, -1): cos = 1 / sqrt(1 + a^2 + b^2)
    expect = math.degrees(math.acos(1 / math.sqrt(1 + a * a + b * b)))
    got = M.mad(tilted, frontal, mask, FOV)
    assert got.item() == pytest.approx(expect, abs=1e-6)
    n = M.normals_from_depth(tilted, FOV)[0, 5, 7]
    assert torch.allclose(n, torch.tensor([a, b, -1.0], dtype=torch.float64) / math.sqrt(1 + a * a + b * b))


def test_mad_is_per_image_and_ignores_nan_outside_mask():
    s = 24
    gt = torch.cat([torch.full((1, s, s), 1.0), torch.full((1, s, s), 1.0)]).double()
    pred = torch.cat([_plane_depth(s, 1.0, 0.0), gt[1:].clone()])
    gt[:, :4] = float("nan")
    pred[:, -3:] = float("nan")
    mask = M.evaluation_mask(gt, torch.isfinite(pred))
    got = M.mad(pred, gt, mask, FOV)
    assert got[0].item() == pytest.approx(45.0, abs=1e-6) and got[1].item() == pytest.approx(0.0, abs=1e-6)


def test_mad_refuses_mask_without_normals():
    gt = _face_depth()
    with pytest.raises(ValueError, match="erode the mask"):
        M.mad(gt, gt, torch.isfinite(gt), FOV)


# ---------------------------------------------------------------------------------------- SSIM, PSNR


def _image_pair(h=40, w=48, seed=0):
    g = torch.Generator().manual_seed(seed)
    base = F.interpolate(
        torch.rand(2, 3, h // 4, w // 4, generator=g), size=(h, w), mode="bilinear", align_corners=False
    )
    noisy = (base + 0.08 * torch.randn(base.shape, generator=g)).clamp(0, 1)
    return base.double(), noisy.double()


def _skimage_ssim(x: torch.Tensor, y: torch.Tensor, full=False):
    return structural_similarity(
        x.permute(1, 2, 0).numpy(),
        y.permute(1, 2, 0).numpy(),
        gaussian_weights=True,
        sigma=1.5,
        use_sample_covariance=False,
        data_range=1.0,
        channel_axis=-1,
        full=full,
    )


def test_ssim_matches_skimage():
    x, y = _image_pair()
    got = M.ssim(x, y)
    for i in range(2):
        ref = _skimage_ssim(x[i], y[i])
        assert abs(got[i].item() - ref) < 1e-3
        assert got[i].item() == pytest.approx(ref, abs=1e-9)  # in fact the same computation
    assert 0.2 < got.min() and got.max() < 0.99
    assert torch.allclose(M.ssim(x, x), torch.ones(2, dtype=torch.float64))


def test_ssim_map_matches_skimage_full_map_and_mask_averages_it():
    x, y = _image_pair(seed=3)
    _, s_ref = _skimage_ssim(x[0], y[0], full=True)
    s = M.ssim_map(x, y)[0].numpy()
    np.testing.assert_allclose(s, s_ref.mean(-1), atol=1e-9)  # borders included
    mask = torch.zeros(2, 40, 48, dtype=torch.bool)
    mask[:, 10:30, 12:40] = True
    got = M.ssim(x, y, mask)
    assert got[0].item() == pytest.approx(float(s_ref.mean(-1)[10:30, 12:40].mean()), abs=1e-9)
    # pixels closer than the window radius to the border are left out, as in skimage
    edge = torch.zeros_like(mask)
    edge[:, :5] = True
    with pytest.raises(ValueError, match="empty"):
        M.ssim(x, y, edge)


def test_psnr_matches_skimage_and_mask():
    x, y = _image_pair(seed=5)
    got = M.psnr(x, y)
    ref = peak_signal_noise_ratio(x[1].numpy(), y[1].numpy(), data_range=1.0)
    assert got[1].item() == pytest.approx(ref, abs=1e-9)
    mask = torch.zeros(2, 40, 48, dtype=torch.bool)
    mask[:, 5:15, 5:25] = True
    mse = ((x - y) ** 2)[0, :, 5:15, 5:25].mean().item()
    assert M.psnr(x, y, mask)[0].item() == pytest.approx(10 * math.log10(1 / mse), abs=1e-9)
    assert torch.isinf(M.psnr(x, x)).all()


# --------------------------------------------------------------------------------------------- table


def test_summarize():
    mean, std = M.summarize(torch.tensor([1.0, 2.0, 3.0, 4.0]))
    assert mean == pytest.approx(2.5) and std == pytest.approx(np.std([1, 2, 3, 4], ddof=1))
    assert M.summarize([2.0])[0] == 2.0 and math.isnan(M.summarize([2.0])[1])
    with pytest.raises(ValueError, match="1 of 2 values are not finite"):
        M.summarize([1.0, float("nan")])
    with pytest.raises(ValueError, match="no values"):
        M.summarize([])
