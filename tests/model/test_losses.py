"""The losses equal their formulas on hand-made inputs."""

import math

import torch

from lap_model.config import LossConfig
from lap_model.losses import (
    calibrated_l1,
    dssim_map,
    relaxed_consistency,
    relaxed_mask_from_regions,
    structural_term,
)


def test_equation_3_on_a_hand_made_example():
    recon = torch.tensor([[[[0.5, -0.5]]]])  # (1, 1, 1, 2)
    image = torch.tensor([[[[0.0, 0.0]]]])
    sigma = torch.tensor([[[[1.0, 2.0]]]])
    # -ln( 1/(sqrt2 s) exp(-sqrt2 |d| / s) ) per pixel, averaged
    expected = (
        sum(-math.log(1 / (math.sqrt(2) * s) * math.exp(-math.sqrt(2) * 0.5 / s)) for s in (1.0, 2.0)) / 2
    )
    assert abs(float(calibrated_l1(recon, image, sigma, eps=0.0)) - expected) < 1e-6


def test_equation_3_respects_the_mask():
    recon = torch.tensor([[[[1.0, 9.0]]]])
    image = torch.zeros(1, 1, 1, 2)
    sigma = torch.ones(1, 1, 1, 2)
    mask = torch.tensor([[[[True, False]]]])
    expected = math.log(math.sqrt(2)) + math.sqrt(2) * 1.0
    assert abs(float(calibrated_l1(recon, image, sigma, mask, eps=0.0)) - expected) < 1e-6


def test_equation_5_weights_regions_and_normalises_by_the_mask_sum():
    recon = torch.tensor([[[[1.0, 1.0, 1.0]]]])
    image = torch.zeros(1, 1, 1, 3)
    sigma = torch.ones(1, 1, 1, 3)
    regions = torch.tensor([[[0, 1, 2]]], dtype=torch.uint8)  # background, face, eye
    m = relaxed_mask_from_regions(regions, 0.3)
    assert torch.allclose(m, torch.tensor([[[[0.0, 1.0, 0.3]]]]))
    got = float(relaxed_consistency(recon, image, sigma, m, eps=0.0))
    ln = math.log(math.sqrt(2))
    expected = (3 * ln + math.sqrt(2) * (0 + 1.0 + 0.3)) / 1.3
    assert abs(got - expected) < 1e-6


def test_lower_error_gives_lower_loss_and_sigma_optimum_is_the_error():
    """For a fixed error e, eq. 3 is minimal at sigma = sqrt(2) e (its Laplace maximum likelihood)."""
    e = 0.2
    recon = torch.full((1, 1, 4, 4), e)
    image = torch.zeros(1, 1, 4, 4)
    losses = {
        s: float(calibrated_l1(recon, image, torch.full((1, 1, 4, 4), s)))
        for s in (0.1, math.sqrt(2) * e, 0.6)
    }
    best = min(losses, key=losses.get)
    assert abs(best - math.sqrt(2) * e) < 1e-9


def test_dssim_is_zero_for_identical_images_and_positive_otherwise():
    torch.manual_seed(0)
    a = torch.rand(2, 3, 16, 16) * 2 - 1
    assert float(dssim_map(a, a).abs().max()) < 1e-6
    b = a + 0.3 * torch.randn_like(a)
    d = dssim_map(a, b)
    assert d.shape == (2, 1, 16, 16) and float(d.min()) >= 0 and float(d.mean()) > 0.05


def test_structural_term_is_calibrated_like_unsup3d():
    torch.manual_seed(0)
    a = torch.rand(1, 3, 16, 16) * 2 - 1
    b = a + 0.3 * torch.randn_like(a)
    valid = torch.ones(1, 16, 16, dtype=torch.bool)[:, None]
    sigma = torch.full((1, 1, 4, 4), 0.5)
    cfg = LossConfig()
    err = torch.nn.functional.avg_pool2d(dssim_map(b, a), 4)
    expected = (err / (2 * 0.25 + cfg.eps) + math.log(0.5 + cfg.eps)).mean()
    assert abs(float(structural_term(b, a, sigma, valid, cfg)) - float(expected)) < 1e-6


def test_view_supervision_is_zero_at_the_true_pose_and_ignores_padding():
    from types import SimpleNamespace

    from lap_model.losses import view_supervision

    poses = torch.tensor([[[5.0, -20.0, 2.0], [0.0, 30.0, -4.0]]])
    shifts = torch.tensor([[[0.01, -0.02, 0.03], [0.0, 0.0, 0.0]]])
    raw = torch.cat([poses / 60.0, shifts[..., :2] / 0.1, torch.zeros(1, 2, 1)], -1)
    mask = torch.tensor([[True, False]])
    exact = view_supervision(SimpleNamespace(view=raw), poses, shifts, mask, 60.0, 0.1)
    assert float(exact) < 1e-6
    wrong = raw.clone()
    wrong[0, 1] += 0.5  # the padded photo: not counted
    assert float(view_supervision(SimpleNamespace(view=wrong), poses, shifts, mask, 60.0, 0.1)) < 1e-6
    wrong[0, 0, 1] += 10.0 / 60.0  # yaw off by 10 deg: one angle of three, in tens of degrees
    wrong[0, 0, 3] += 0.01 / 0.1  # x off by 0.01: one shift of two, in hundredths
    value = view_supervision(SimpleNamespace(view=wrong.requires_grad_()), poses, shifts, mask, 60.0, 0.1)
    assert math.isclose(float(value), 1.0 / 3.0 + 1.0 / 2.0, rel_tol=1e-5)
    value.backward()
    assert wrong.grad[0, 0].abs().sum() > 0 and wrong.grad[0, 1].abs().sum() == 0
