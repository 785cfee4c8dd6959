"""lap_model.camera: the numpy camera agrees with itself, with the torch renderer and with RendererConfig."""

import numpy as np
import pytest
import torch

from lap_model import camera
from lap_model.config import RendererConfig
from lap_model.renderer import camera as torch_camera


def test_constants_are_the_renderer_config_ones():
    cfg = RendererConfig()
    assert camera.FOV_DEG == cfg.fov_deg
    assert camera.ROT_CENTER_DEPTH == cfg.rot_center_depth
    assert camera.BORDER_DEPTH == cfg.border_depth
    assert 0 < camera.FRAMING_OVAL_WIDTH < 1 and 0 < camera.FRAMING_EYE_HEIGHT < 0.5
    assert camera.FRAMING_OVAL_LANDMARKS == (234, 454)


@pytest.mark.parametrize("size", [2, 64, 128, 256])
def test_focal_length_puts_the_outer_pixel_centres_at_half_the_fov(size):
    f, c = camera.focal_length(size), camera.principal_point(size)
    assert c == (size - 1) / 2
    assert np.isclose(np.degrees(np.arctan(c / f)), camera.FOV_DEG / 2, rtol=1e-12)
    assert torch_camera.focal_length(size, camera.FOV_DEG) == f  # one implementation


def test_project_inverts_back_project():
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.9, 1.1, (32, 32))
    points = camera.back_project(depth)
    uv = camera.project(points, 32)
    v, u = np.mgrid[0:32, 0:32]
    np.testing.assert_allclose(uv, np.stack([u, v], -1), atol=1e-12)
    np.testing.assert_allclose(camera.pixels_to_points(uv, depth, 32), points, atol=1e-12)


def test_back_project_matches_the_torch_renderer():
    depth = np.random.default_rng(1).uniform(0.9, 1.1, (16, 16))
    ours = camera.back_project(depth, 12.0)
    theirs = torch_camera.depth_to_points(torch.from_numpy(depth)[None], 12.0)[0].numpy()
    np.testing.assert_allclose(ours, theirs, atol=1e-14)


def test_rotation_matches_the_torch_renderer_on_random_angles():
    angles = np.random.default_rng(2).uniform(-90, 90, (50, 3))
    theirs = torch_camera.euler_to_rotation(torch.from_numpy(np.radians(angles))).numpy()
    for a, r in zip(angles, theirs, strict=True):
        ours = camera.rotation_matrix(a)
        np.testing.assert_allclose(ours, r, atol=1e-12)
        np.testing.assert_allclose(ours @ ours.T, np.eye(3), atol=1e-12)


def test_rotation_order_is_roll_yaw_pitch():
    def about(axis, deg):
        angles = np.zeros(3)
        angles[axis] = deg
        return camera.rotation_matrix(angles)

    expected = about(2, 30) @ about(1, 20) @ about(0, 10)
    np.testing.assert_allclose(camera.rotation_matrix((10, 20, 30)), expected)
    # positive yaw turns the nose (toward the camera, -z) to image left (-x)
    nose = camera.rotation_matrix((0, 30, 0)) @ np.array([0.0, 0.0, -1.0])
    assert nose[0] < 0


def test_view_transform_matches_the_torch_renderer_and_inverts():
    rng = np.random.default_rng(3)
    points = rng.uniform(-0.1, 0.1, (20, 3)) + [0, 0, 1]
    rotation, translation = rng.uniform(-40, 40, 3), rng.uniform(-0.05, 0.05, 3)
    moved = camera.view_transform(points, rotation, translation)
    R = torch_camera.euler_to_rotation(torch.from_numpy(np.radians(rotation))[None])
    T = torch.from_numpy(translation)[None]
    theirs = torch_camera.transform_points(torch.from_numpy(points)[None], R, T, camera.ROT_CENTER_DEPTH)
    np.testing.assert_allclose(moved, theirs[0].numpy(), atol=1e-12)
    back = camera.inverse_view_transform(moved, rotation, translation)
    np.testing.assert_allclose(back, points, atol=1e-12)
    # the rotation centre stays put under a pure rotation
    centre = camera.rotation_centre()
    np.testing.assert_allclose(camera.view_transform(centre, rotation, (0, 0, 0)), centre, atol=1e-15)
