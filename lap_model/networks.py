"""The networks of LAP (paper sections 3-4), in plain PyTorch.  Tensors in, tensors out: the
encoders, decoders and aggregation of the set, the light / view / confidence nets, the pixel-aligned
residual, and the down / up blocks they share with the personalisation nets (:mod:`lap_model.refiners`).

Widths come from :class:`lap_model.config.NetworkConfig`.  Every network keeps the photos of a
set independent (GroupNorm per image, never BatchNorm across the set), which is what makes the
aggregation invariant to the order of the photos.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


def _norm(ch: int) -> nn.GroupNorm:
    return nn.GroupNorm(max(1, ch // 4) if ch % 4 == 0 else 1, ch)


def down_block(cin: int, cout: int, norm: bool = True) -> nn.Sequential:
    """4x4 stride-2 conv: halves the size.  (B, cin, H, W) -> (B, cout, H/2, W/2)."""
    layers: list[nn.Module] = [nn.Conv2d(cin, cout, 4, 2, 1, bias=not norm)]
    if norm:
        layers.append(_norm(cout))
    layers.append(nn.LeakyReLU(0.2, inplace=True))
    return nn.Sequential(*layers)


def up_block(cin: int, cout: int) -> nn.Sequential:
    """Nearest upsample + 3x3 conv (no checkerboard): (B, cin, H, W) -> (B, cout, 2H, 2W)."""
    return nn.Sequential(
        nn.Upsample(scale_factor=2, mode="nearest"),
        nn.Conv2d(cin, cout, 3, 1, 1, bias=False),
        _norm(cout),
        nn.ReLU(inplace=True),
        nn.Conv2d(cout, cout, 3, 1, 1, bias=False),
        _norm(cout),
        nn.ReLU(inplace=True),
    )


class VectorEncoder(nn.Module):
    """Unsup3D's encoder for the viewpoint and light nets: (B, 3, 64, 64) -> (B, cout) in [-1, 1]."""

    def __init__(self, cout: int, nf: int, zdim: int, zero_init: bool = False):
        super().__init__()
        self.net = nn.Sequential(
            down_block(3, nf, norm=False),  # 32
            down_block(nf, nf * 2, norm=False),  # 16
            down_block(nf * 2, nf * 4, norm=False),  # 8
            down_block(nf * 4, nf * 8, norm=False),  # 4
            nn.Conv2d(nf * 8, zdim, 4, 1, 0),  # 1
            nn.ReLU(inplace=True),
            nn.Conv2d(zdim, cout, 1),
        )
        if zero_init:  # a residual on a prior: the untrained net adds nothing
            nn.init.zeros_(self.net[-1].weight)
            nn.init.zeros_(self.net[-1].bias)

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(image).flatten(1))


class ConfidenceNet(nn.Module):
    """Phi^sigma: (B, 3, 64, 64) -> (sigma_l1 (B, 2, 64, 64), sigma_struct (B, 2, 16, 16)), both > 0.

    Channel 0 is sigma (the plain branch), channel 1 sigma' (the flipped branch).
    """

    def __init__(self, nf: int, zdim: int):
        super().__init__()
        self.enc = nn.Sequential(
            down_block(3, nf),
            down_block(nf, nf * 2),
            down_block(nf * 2, nf * 4),
            down_block(nf * 4, nf * 8),
            nn.Conv2d(nf * 8, zdim, 4, 1, 0),
            nn.ReLU(inplace=True),
        )
        self.to4 = nn.Sequential(nn.ConvTranspose2d(zdim, nf * 8, 4, 1, 0), nn.ReLU(inplace=True))
        self.to8 = up_block(nf * 8, nf * 4)
        self.to16 = up_block(nf * 4, nf * 2)
        self.struct_head = nn.Conv2d(nf * 2, 2, 3, 1, 1)
        self.to32 = up_block(nf * 2, nf)
        self.to64 = up_block(nf, nf)
        self.l1_head = nn.Conv2d(nf, 2, 3, 1, 1)

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x16 = self.to16(self.to8(self.to4(self.enc(image))))
        x64 = self.to64(self.to32(x16))
        return F.softplus(self.l1_head(x64)) + 1e-3, F.softplus(self.struct_head(x16)) + 1e-3


class MultiLevelEncoder(nn.Module):
    """The aggregation encoder delta (section 4.1).

    Each scale's feature goes through a 1x1 conv and average pooling to a vector; the vectors are
    concatenated and fused by a 1x1 conv into the code x_i (c channels).  A second 1x1 conv on the
    same concatenation gives the channel-wise importance logits w_i.

    (B, cin, 64, 64) -> x (B, c), w (B, c); cin = 3 (the photo), or 5 with the landmark prior
    (the photo, its canonical prior depth, normalised, and the prior's mask).
    """

    def __init__(self, nf: int, zdim: int, c: int, cin: int = 3):
        super().__init__()
        chans = [nf, nf * 2, nf * 4, nf * 8]
        self.stages = nn.ModuleList()
        for ch in chans:
            self.stages.append(down_block(cin, ch))  # 32, 16, 8, 4
            cin = ch
        self.to_vector = nn.Sequential(nn.Conv2d(cin, zdim, 4, 1, 0), nn.LeakyReLU(0.2, inplace=True))
        level_dim = max(8, c // 4)
        self.level_proj = nn.ModuleList([nn.Conv2d(ch, level_dim, 1) for ch in chans])
        fused_in = level_dim * len(chans) + zdim
        self.fuse = nn.Sequential(
            nn.Conv2d(fused_in, c, 1), nn.LeakyReLU(0.2, inplace=True), nn.Conv2d(c, c, 1)
        )
        self.weight = nn.Conv2d(fused_in, c, 1)

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        vectors = []
        x = image
        for stage, proj in zip(self.stages, self.level_proj, strict=True):
            x = stage(x)
            vectors.append(F.adaptive_avg_pool2d(proj(x), 1))
        vectors.append(self.to_vector(x))
        cat = torch.cat(vectors, dim=1)
        return self.fuse(cat).flatten(1), self.weight(cat).flatten(1)


def aggregate(codes: torch.Tensor, logits: torch.Tensor, set_mask: torch.Tensor, mode: str):
    """Equation 4: fuse per-photo codes with channel-wise softmax weights across the set.

    codes, logits: (B, N, c); set_mask: (B, N) bool, False for padding.
    Returns (fused (B, c), normalised weights (B, N, c)); padded photos get weight 0.
    ``mode="average"`` is the ablation: equal weights for the valid photos.
    """
    if mode == "average":
        logits = torch.zeros_like(logits)
    logits = logits.masked_fill(~set_mask[..., None], float("-inf"))
    weights = torch.softmax(logits, dim=1)
    return (weights * codes).sum(dim=1), weights


class CodeDecoder(nn.Module):
    """The aggregation decoder phi: (B, c) -> (B, cout, 64, 64), unbounded (callers apply tanh)."""

    def __init__(self, c: int, cout: int, nf: int, zero_init: bool = False):
        super().__init__()
        self.net = nn.Sequential(
            nn.ConvTranspose2d(c, nf * 8, 4, 1, 0),
            nn.ReLU(inplace=True),  # 4
            up_block(nf * 8, nf * 4),  # 8
            up_block(nf * 4, nf * 2),  # 16
            up_block(nf * 2, nf),  # 32
            up_block(nf, nf),  # 64
            nn.Conv2d(nf, cout, 5, 1, 2),
        )
        if zero_init:  # a residual on the landmark prior: the untrained net reproduces the prior
            nn.init.zeros_(self.net[-1].weight)
            nn.init.zeros_(self.net[-1].bias)

    def forward(self, code: torch.Tensor) -> torch.Tensor:
        return self.net(code[:, :, None, None])


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


class PixelAlignedResidual(nn.Module):
    """A pixel-aligned depth residual on the landmark prior: each photo unwrapped into the canonical
    frame (``lap_model.renderer.unwrap_photo``), encoded by a small U-Net encoder, aggregated across
    the set *per pixel* with channel-wise softmax weights (eq. 4 of the paper, at every pixel and
    scale), and decoded with skip connections.

    inputs (B, N, cin, 64, 64) (padding photos included; ``set_mask`` (B, N) bool drops them).
    Returns the raw residual (B, 1, 64, 64), zero at initialisation (the last conv is zeroed).
    """

    def __init__(self, cin: int, nf: int):
        super().__init__()
        chans = [nf, nf * 2, nf * 4, nf * 4]  # 64, 32, 16, 8
        first = nn.Sequential(nn.Conv2d(cin, nf, 3, 1, 1), nn.LeakyReLU(0.2, inplace=True))
        downs = [down_block(a, b) for a, b in zip(chans, chans[1:], strict=False)]
        self.encoders = nn.ModuleList([first] + downs)
        self.weights = nn.ModuleList([nn.Conv2d(ch, ch, 1) for ch in chans])
        self.ups = nn.ModuleList([up_block(chans[i + 1], chans[i]) for i in range(3)])
        self.merges = nn.ModuleList([
            nn.Sequential(nn.Conv2d(2 * ch, ch, 3, 1, 1), nn.ReLU(inplace=True)) for ch in chans[:3]
        ])  # fmt: skip
        self.head = nn.Conv2d(nf, 1, 3, 1, 1)
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)

    def _aggregate(self, feature: torch.Tensor, weight: nn.Module, b: int, set_mask: torch.Tensor):
        """(B N, C, H, W) -> (B, C, H, W): the softmax-weighted mean over each set's valid photos."""
        x = feature.view(b, -1, *feature.shape[1:])
        logits = weight(feature).view_as(x).masked_fill(~set_mask[:, :, None, None, None], float("-inf"))
        return (torch.softmax(logits, dim=1) * x).sum(dim=1)

    def forward(self, inputs: torch.Tensor, set_mask: torch.Tensor) -> torch.Tensor:
        b = inputs.shape[0]
        x, fused = inputs.flatten(0, 1), []
        for encoder, weight in zip(self.encoders, self.weights, strict=True):
            x = encoder(x)
            fused.append(self._aggregate(x, weight, b, set_mask))
        y = fused[-1]
        for i in (2, 1, 0):
            y = self.merges[i](torch.cat([self.ups[i](y), fused[i]], dim=1))
        return self.head(y)
