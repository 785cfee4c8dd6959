"""The test-time fits' shared pieces (lap_model.renderer.photometric): the Adam engine with early
stopping, and shrinking an image in the camera's pixel convention."""

import numpy as np
import torch

from lap_model import camera
from lap_model.renderer.photometric import converged, descend, shrink


def test_descend_minimises_and_projects():
    x = torch.tensor([3.0, -2.0], requires_grad=True)
    taken = descend(lambda: ((x - 1.0) ** 2).sum(), [x], 300, lr=0.1, project=lambda: x.clamp_(max=0.5))
    assert taken == 300  # no tolerance: every step runs
    assert torch.allclose(x.detach(), torch.tensor([0.5, 0.5]), atol=1e-3)  # the box's corner nearest 1


def test_descend_stops_once_the_loss_stalls():
    x = torch.tensor([3.0], requires_grad=True)
    taken = descend(lambda: ((x - 1.0) ** 2).sum(), [x], 1000, lr=0.1, tolerance=1e-3, patience=10)
    assert 20 < taken < 1000
    assert float((x.detach() - 1.0) ** 2) < 0.02 * 4.0  # most of the way from the start's loss of 4


def test_converged_compares_the_best_of_the_window_with_the_best_before():
    falling = [1.0 / (k + 1) for k in range(40)]
    assert not converged(falling, 10, 0.01)
    assert converged([1.0] * 21, 10, 0.01)
    assert not converged([1.0] * 20, 10, 0.01)  # too short to judge
    assert not converged([1.0] * 40, 10, 0.0)  # a tolerance of 0 never stops
    noisy_flat = [1.0, 0.9] * 20  # Adam's step-to-step noise is not progress
    assert converged(noisy_flat, 10, 0.01)


def test_shrink_keeps_the_cameras_rays_on_the_same_content():
    """A map that is a linear function of each pixel's ray (its x / z on the image plane) stays that
    function of the rays at the smaller side: what each pixel sees does not move or scale."""
    for size, side in ((128, 32), (128, 64), (64, 32)):
        ramp = (np.arange(size) - camera.principal_point(size)) / camera.focal_length(size)
        image = torch.from_numpy(np.tile(ramp, (size, 1))).float()[None, None].expand(1, 2, size, size)
        small = shrink(image.contiguous(), side)[0, 0].numpy()
        expected = (np.arange(side) - camera.principal_point(side)) / camera.focal_length(side)
        inner = slice(2, side - 2)  # the reflected border bends the ramp's last pixels a little
        assert small.shape == (side, side)
        np.testing.assert_allclose(small[inner, inner], np.tile(expected, (side, 1))[inner, inner], atol=1e-5)


def test_shrink_low_passes_and_keeps_constants():
    flat = torch.full((1, 3, 64, 64), 0.25)
    assert torch.allclose(shrink(flat, 16), torch.full((1, 3, 16, 16), 0.25), atol=1e-6)
    checker = (torch.arange(64)[:, None] + torch.arange(64)[None]) % 2
    small = shrink(checker.float()[None, None], 16)
    assert float(small.std()) < 0.02 and abs(float(small.mean()) - 0.5) < 0.02  # no aliasing
    same = torch.rand(1, 1, 32, 32)
    assert shrink(same, 32) is same
