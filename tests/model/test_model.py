"""The LAP model: shapes for every variant and size, order invariance, N = 1, state-dict round trip."""

import subprocess
import sys

import pytest
import torch

from lap_model.config import ConfigError, ModelConfig, NetworkConfig, from_dict
from lap_model.model import LAPModel
from lap_model.networks import aggregate, count_parameters

torch.manual_seed(0)


def small_cfg(**network):
    return ModelConfig(network=NetworkConfig(nf=8, zdim=16, agg_channels=16, **network))


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    return LAPModel(small_cfg()).eval()


def photos(b=2, n=3):
    return torch.rand(b, n, 3, 64, 64) * 2 - 1


@pytest.mark.parametrize("resolution", [64, 128, 256])
def test_output_shapes_at_every_resolution(model, resolution):
    with torch.no_grad():
        out = model(photos(), resolution=resolution)
    r = resolution
    assert out.canon_depth.shape == (2, 64, 64)
    assert out.canon_albedo.shape == (2, 3, 64, 64)
    assert out.recon.shape == (2, 3, 3, 64, 64) and out.recon_flip.shape == (2, 3, 3, 64, 64)
    assert out.target_depth.shape == (2, r, r)
    assert out.target_albedo.shape == (2, 3, r, r)
    assert out.target_normal.shape == (2, r, r, 3)
    assert out.target_recon.shape == (2, 3, r, r)
    assert out.target_mask.shape == (2, r, r) and out.target_mask.dtype == torch.bool
    assert out.target_conf.shape == (2, 2, r, r)
    assert out.view.shape == (2, 3, 6) and out.light.shape == (2, 3, 4)
    assert out.weights_albedo.shape == (2, 3, 16)
    assert torch.allclose(out.photo_weights.sum(1), torch.ones(2))
    d = out.target_depth
    assert float(d.min()) >= 0.9 - 1e-5 and float(d.max()) <= 1.1 + 1e-5
    assert torch.allclose(d[:, :, :2], torch.full_like(d[:, :, :2], 1.05))


@pytest.mark.parametrize(
    "variant",
    [
        dict(aggregation="average"),
        dict(injection="full"),
        dict(injection="vector"),
        dict(injection="none"),
        dict(filtered_connection=False),
    ],
)
def test_every_variant_gives_the_documented_shapes(variant):
    m = LAPModel(small_cfg(**variant)).eval()
    with torch.no_grad():
        for r in (64, 128):
            out = m(photos(1, 2), resolution=r)
            assert out.target_depth.shape == (1, r, r)
            assert out.target_albedo.shape == (1, 3, r, r)
    if variant.get("filtered_connection") is False:
        assert out.attention == ()
    else:
        assert len(out.attention) > 0 and all(
            0 <= float(a.min()) and float(a.max()) <= 1 for a in out.attention
        )


def test_aggregation_is_invariant_to_photo_order(model):
    x = photos(1, 5)
    perm = torch.tensor([3, 0, 4, 2, 1])
    with torch.no_grad():
        a = model(x, render_set=False)
        b = model(x[:, perm], target_index=int((perm == 0).nonzero()), render_set=False)
    assert torch.allclose(a.canon_depth, b.canon_depth, atol=1e-5)
    assert torch.allclose(a.canon_albedo, b.canon_albedo, atol=1e-5)
    assert torch.allclose(a.target_depth, b.target_depth, atol=1e-5)
    assert torch.allclose(a.photo_weights[0, perm], b.photo_weights[0], atol=1e-6)


def test_a_set_of_one_photo_works_and_has_weight_one(model):
    with torch.no_grad():
        out = model(photos(2, 1))
    assert torch.allclose(out.photo_weights, torch.ones(2, 1))
    assert torch.isfinite(out.target_recon).all()


def test_padding_in_a_set_changes_nothing(model):
    x = photos(1, 3)
    padded = torch.cat([x, torch.rand(1, 2, 3, 64, 64)], dim=1)
    mask = torch.tensor([[True, True, True, False, False]])
    with torch.no_grad():
        a = model(x, render_set=False)
        b = model(padded, set_mask=mask, render_set=False)
    assert torch.allclose(a.canon_depth, b.canon_depth, atol=1e-5)
    assert float(b.photo_weights[0, 3:].abs().max()) == 0.0


def test_softmax_weights_follow_equation_4():
    codes = torch.randn(2, 4, 8)
    logits = torch.randn(2, 4, 8)
    mask = torch.ones(2, 4, dtype=torch.bool)
    fused, w = aggregate(codes, logits, mask, "adaptive")
    expected_w = torch.exp(logits) / torch.exp(logits).sum(1, keepdim=True)
    assert torch.allclose(w, expected_w, atol=1e-6)
    assert torch.allclose(fused, (expected_w * codes).sum(1), atol=1e-6)
    fused_avg, w_avg = aggregate(codes, logits, mask, "average")
    assert torch.allclose(fused_avg, codes.mean(1), atol=1e-6)


def test_refiner_starts_as_the_identity(model):
    """The residual head is zero at initialisation: stage 2 starts from d_t = d_c, a_t = a_c."""
    with torch.no_grad():
        out = model(photos(1, 2), resolution=64, render_set=False)
    assert torch.allclose(out.target_depth, out.canon_depth, atol=2e-3)
    assert torch.allclose(out.target_albedo, out.canon_albedo, atol=2e-3)


def test_state_dict_round_trip(model):
    clone = LAPModel(small_cfg())
    clone.load_state_dict(model.state_dict())
    x = photos(1, 2)
    with torch.no_grad():
        a, b = model(x, resolution=128), clone.eval()(x, resolution=128)
    assert torch.equal(a.target_depth, b.target_depth)
    assert torch.equal(a.target_recon, b.target_recon)


def test_gradients_reach_every_network_in_joint_training():
    m = LAPModel(small_cfg())
    opt = torch.optim.SGD(m.parameters(), lr=0.1)
    x = photos(1, 2)
    # the refiners' heads start at zero (identity refinement), so one step opens the path to the injection
    for _ in range(2):
        opt.zero_grad()
        out = m(x, resolution=64)
        (out.recon.mean() + out.target_recon.mean() + out.conf.mean() + out.conf_struct.mean()).backward()
        opt.step()
    for name in (
        "view_net",
        "light_net",
        "conf_net",
        "albedo_encoder",
        "depth_encoder",
        "albedo_decoder",
        "depth_decoder",
        "albedo_injection",
        "depth_injection",
    ):
        grads = [p.grad for p in getattr(m, name).parameters() if p.grad is not None]
        assert grads and any(float(g.abs().sum()) > 0 for g in grads), name


def test_bad_configuration_fails_clearly():
    with pytest.raises(ConfigError, match="unknown config key"):
        from_dict({"model": {"network": {"nff": 3}}})
    with pytest.raises(ConfigError, match="not supported"):
        NetworkConfig(target_sizes=(96,))
    with pytest.raises(ConfigError, match="aggregation"):
        NetworkConfig(aggregation="max")
    m = LAPModel(small_cfg(target_sizes=(64,)))
    with pytest.raises(ConfigError, match="resolution 96"):
        m(photos(1, 1), resolution=96)
    with pytest.raises(ConfigError, match="N = 0"):
        m(torch.zeros(1, 0, 3, 64, 64))
    with pytest.raises(ConfigError, match="64x64"):
        m(torch.zeros(1, 1, 3, 32, 32))


def test_a_64_px_model_serves_128_px_by_upsampling_its_64_px_personalisation():
    m = LAPModel(small_cfg(target_sizes=(64,))).eval()
    x = photos(1, 2)
    with torch.no_grad():
        small = m(x, resolution=64, render_set=False)
        big = m(x, resolution=128, render_set=False)
    assert big.target_depth.shape == (1, 128, 128) and big.target_albedo.shape == (1, 3, 128, 128)
    up = torch.nn.functional.interpolate(small.target_albedo, size=(128, 128), mode="bilinear",
                                         align_corners=True)  # fmt: skip
    assert torch.allclose(big.target_albedo, up, atol=1e-6)
    inner = big.target_depth[:, :, 4:-4]  # the 2-pixel border is pinned again at 128 px
    gap = abs(float(inner.mean() - small.target_depth[:, :, 2:-2].mean()))
    assert torch.isfinite(inner).all() and gap < 0.01


def test_default_width_is_small_enough_to_ship():
    n = count_parameters(LAPModel())
    assert n < 10_000_000  # about 9.4 M: 19 MB in float16


def test_import_lap_model_loads_no_bpy():
    code = (
        "import sys, lap_model, lap_model.model, lap_model.train, lap_model.losses, lap_model.renderer;"
        "print('bpy' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
