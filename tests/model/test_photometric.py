"""The test-time fits' shared Adam engine (lap_model.renderer.photometric.descend)."""

import torch

from lap_model.renderer.photometric import descend


def test_descend_minimises_and_projects():
    x = torch.tensor([3.0, -2.0], requires_grad=True)
    descend(lambda: ((x - 1.0) ** 2).sum(), [x], 300, lr=0.1, project=lambda: x.clamp_(max=0.5))
    assert torch.allclose(x.detach(), torch.tensor([0.5, 0.5]), atol=1e-3)  # the box's corner nearest 1
