"""What one forward pass of the LAP model says: :class:`LAPOutput`, the canonical maps, each photo's
view, light and confidence, the set's rebuilds and the target branch (shapes as in :mod:`lap_model.model`).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class LAPOutput:
    """What one forward pass says.  Images are in [-1, 1]; depth in model units."""

    canon_depth: torch.Tensor  # (B, S, S) d_c
    canon_albedo: torch.Tensor  # (B, 3, S, S) a_c
    weights_albedo: torch.Tensor  # (B, N, c) normalised channel weights of eq. 4 (0 for padding)
    weights_depth: torch.Tensor  # (B, N, c)
    photo_weights: torch.Tensor  # (B, N) mean channel weight per photo, sums to 1 over the set
    view: torch.Tensor  # (B, N, 6) raw viewpoint (tanh) of every photo
    light: torch.Tensor  # (B, N, 4) raw light (tanh) of every photo
    conf: torch.Tensor  # (B, N, 2, S, S) sigma, sigma' for eq. 3 / eq. 5
    conf_struct: torch.Tensor  # (B, N, 2, S/4, S/4) for the structural term
    recon: torch.Tensor | None  # (B, N, 3, S, S) each photo rebuilt from (a_c, d_c) - eq. 1
    recon_flip: torch.Tensor | None  # (B, N, 3, S, S) the same from the flipped (a_c', d_c') - eq. 2
    recon_mask: torch.Tensor | None  # (B, N, S, S) bool, valid pixels of both
    target_index: torch.Tensor  # (B,) long
    target_depth: torch.Tensor  # (B, R, R) d_t
    target_albedo: torch.Tensor  # (B, 3, R, R) a_t
    target_normal: torch.Tensor  # (B, R, R, 3)
    target_shading: torch.Tensor  # (B, 1, R, R) in the canonical frame
    target_view: torch.Tensor  # (B, 6)
    target_light: torch.Tensor  # (B, 4)
    target_conf: torch.Tensor  # (B, 2, R, R)
    target_conf_struct: torch.Tensor  # (B, 2, R/4, R/4)
    target_recon: torch.Tensor  # (B, 3, R, R)
    target_recon_flip: torch.Tensor | None  # (B, 3, R, R); None when forward(render_flip=False)
    target_mask: torch.Tensor  # (B, R, R) bool
    target_view_depth: torch.Tensor  # (B, R, R) depth in the target photo's view (fill outside the mask)
    attention: tuple[torch.Tensor, ...]  # filtered-connection masks A of the depth refiner, (B, 1, h, w)
    # (B, N) model units: each photo's depth shift, added to its view's z translation.  The networks
    # predict none (the model's z range is 0); the collection fit finds one (the target's stays 0).
    view_z: torch.Tensor | None = None

    def depth_shift(self, index: int) -> float:
        """Photo ``index``'s depth shift of batch item 0 (:attr:`view_z`), model units; 0 without one."""
        return 0.0 if self.view_z is None else float(self.view_z[0, index])
