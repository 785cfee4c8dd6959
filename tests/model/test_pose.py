"""A pose and light in their three forms (lap_model.pose): raw, results, fitted units."""

import numpy as np
import pytest
import torch

from lap_model.config import RendererConfig
from lap_model.pose import (
    light_of_raw,
    light_of_slopes,
    light_slopes,
    raw_with_depth_shift,
    shading_of_slopes,
    view_of_raw,
    view_of_units,
    view_units,
)
from lap_model.renderer import view_to_rt
from lap_model.results import Light, View

CFG = RendererConfig()


def test_a_raw_view_is_its_angles_and_translation_over_the_ranges_plus_the_depth_shift():
    raw = torch.tensor([0.1, -0.2, 0.05, 0.3, -0.4, 0.9])  # the raw z counts for nothing: range 0
    view = view_of_raw(raw, CFG, z_shift=0.02)
    assert view.rotation_deg == pytest.approx((6.0, -12.0, 3.0), abs=1e-5)
    assert view.translation == pytest.approx((0.03, -0.04, 0.02), abs=1e-6)
    units = view_units(view)
    back = view_of_units(units)
    assert back.rotation_deg == pytest.approx(view.rotation_deg) and back.translation == pytest.approx(
        view.translation)
    # the same rotation and translation through the renderer, raw in the model's camera or in view units
    shifted, cfg = raw_with_depth_shift(raw[None], CFG)
    assert cfg.z_translation_range == 1.0 and float(shifted[0, 5]) == 0.0  # the networks' z: range 0
    shifted[0, 5] += 0.02  # the fit's depth shift, in model units
    rot_raw, t_raw = view_to_rt(shifted, cfg)
    rot_units, t_units = view_to_rt(units[None], CFG.in_view_units())
    assert torch.allclose(rot_raw, rot_units, atol=1e-6) and torch.allclose(t_raw, t_units, atol=1e-6)


def test_a_light_round_trips_through_slope_units_and_keeps_a_light_from_behind():
    front = light_of_raw(torch.tensor([0.2, -0.4, 0.3, -0.5]), CFG)
    assert isinstance(front, Light)
    assert (front.ambient, front.diffuse) == pytest.approx((0.6, 0.3))
    assert np.linalg.norm(front.direction) == pytest.approx(1.0) and front.direction[2] < 0
    for light in (front, Light(0.4, 0.5, (0.6, 0.0, 0.8))):  # the second lights the surface from behind
        values, sign = light_slopes(light)
        back = light_of_slopes(values, sign)
        assert back.direction == pytest.approx(light.direction, abs=1e-6)
        assert (back.ambient, back.diffuse) == pytest.approx((light.ambient, light.diffuse))
        _, _, direction = shading_of_slopes(values[None], sign)
        assert direction[0].tolist() == pytest.approx(list(light.direction), abs=1e-6)


def test_raw_lights_in_slope_units_shade_as_the_renderer_does():
    """Both fits move lights in slope units: the collection fit converts the networks' raw lights there
    and back, and shades them as ``light_from_raw`` shades the raw ones."""
    from lap_model.pose import raw_of_slopes, slopes_of_raw
    from lap_model.renderer import light_from_raw

    raw = torch.tensor([[0.2, -0.4, 0.3, -0.5], [-1.0, 1.0, -0.9, 0.7]])
    values = slopes_of_raw(raw, CFG)
    assert torch.allclose(raw_of_slopes(values, CFG), raw, atol=1e-6)
    for ours, renderers in zip(shading_of_slopes(values, -1.0), light_from_raw(raw, CFG), strict=True):
        assert torch.allclose(ours, renderers, atol=1e-6)
    single = light_slopes(light_of_raw(raw[0], CFG))
    assert single[1] == -1.0 and torch.allclose(single[0], values[0], atol=1e-6)


def test_view_units_are_a_views_numbers():
    view = View((1.0, -2.0, 3.0), (0.01, 0.02, -0.03))
    assert view_units(view).tolist() == pytest.approx([1.0, -2.0, 3.0, 0.01, 0.02, -0.03])
