"""The networks of LAP (paper sections 3-4), in plain PyTorch.  Tensors in, tensors out.

Widths come from :class:`lap_model.config.NetworkConfig`.  Every network keeps the photos of a
set independent (GroupNorm per image, never BatchNorm across the set), which is what makes the
aggregation invariant to the order of the photos.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from .config import NetworkConfig


def _norm(ch: int) -> nn.GroupNorm:
    return nn.GroupNorm(max(1, ch // 4) if ch % 4 == 0 else 1, ch)


def _down(cin: int, cout: int, norm: bool = True) -> nn.Sequential:
    """4x4 stride-2 conv: halves the size.  (B, cin, H, W) -> (B, cout, H/2, W/2)."""
    layers: list[nn.Module] = [nn.Conv2d(cin, cout, 4, 2, 1, bias=not norm)]
    if norm:
        layers.append(_norm(cout))
    layers.append(nn.LeakyReLU(0.2, inplace=True))
    return nn.Sequential(*layers)


def _up(cin: int, cout: int) -> nn.Sequential:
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
            _down(3, nf, norm=False),  # 32
            _down(nf, nf * 2, norm=False),  # 16
            _down(nf * 2, nf * 4, norm=False),  # 8
            _down(nf * 4, nf * 8, norm=False),  # 4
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
            _down(3, nf),
            _down(nf, nf * 2),
            _down(nf * 2, nf * 4),
            _down(nf * 4, nf * 8),
            nn.Conv2d(nf * 8, zdim, 4, 1, 0),
            nn.ReLU(inplace=True),
        )
        self.to4 = nn.Sequential(nn.ConvTranspose2d(zdim, nf * 8, 4, 1, 0), nn.ReLU(inplace=True))
        self.to8 = _up(nf * 8, nf * 4)
        self.to16 = _up(nf * 4, nf * 2)
        self.struct_head = nn.Conv2d(nf * 2, 2, 3, 1, 1)
        self.to32 = _up(nf * 2, nf)
        self.to64 = _up(nf, nf)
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
            self.stages.append(_down(cin, ch))  # 32, 16, 8, 4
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
            _up(nf * 8, nf * 4),  # 8
            _up(nf * 4, nf * 2),  # 16
            _up(nf * 2, nf),  # 32
            _up(nf, nf),  # 64
            nn.Conv2d(nf, cout, 5, 1, 2),
        )
        if zero_init:  # a residual on the landmark prior: the untrained net reproduces the prior
            nn.init.zeros_(self.net[-1].weight)
            nn.init.zeros_(self.net[-1].bias)

    def forward(self, code: torch.Tensor) -> torch.Tensor:
        return self.net(code[:, :, None, None])


class InjectionEncoder(nn.Module):
    """delta^t: encodes the target photo into the features that attribute injection may use.

    (B, 3, 64, 64) -> {32: (B, nf, 32, 32), 16: ..., 8: (B, 4nf, 8, 8), 4: (B, 8nf, 4, 4), 1: (B, zdim, 1, 1)}
    """

    def __init__(self, nf: int, zdim: int):
        super().__init__()
        self.d32, self.d16 = _down(3, nf), _down(nf, nf * 2)
        self.d8, self.d4 = _down(nf * 2, nf * 4), _down(nf * 4, nf * 8)
        self.d1 = nn.Sequential(nn.Conv2d(nf * 8, zdim, 4, 1, 0), nn.LeakyReLU(0.2, inplace=True))

    def forward(self, image: torch.Tensor) -> dict[int, torch.Tensor]:
        f32 = self.d32(image)
        f16 = self.d16(f32)
        f8 = self.d8(f16)
        f4 = self.d4(f8)
        return {32: f32, 16: f16, 8: f8, 4: f4, 1: self.d1(f4)}


class ChannelSelect(nn.Module):
    """Learned channel-wise selection of an injected feature, fused with the refiner's own.

    sel = sigmoid(MLP(avgpool(f_t))) picks channels of f_t; the result is concatenated to the
    refiner feature and mixed back by a 1x1 conv.  (B, Ct, h, w), (B, C, h, w) -> (B, C, h, w)
    """

    def __init__(self, c_target: int, c_own: int):
        super().__init__()
        self.select = nn.Sequential(nn.Linear(c_target, c_target), nn.Sigmoid())
        self.mix = nn.Conv2d(c_own + c_target, c_own, 1)

    def forward(self, injected: torch.Tensor, own: torch.Tensor) -> torch.Tensor:
        if injected.shape[-1] != own.shape[-1]:
            injected = F.interpolate(injected, size=own.shape[-2:], mode="bilinear", align_corners=False)
        weights = self.select(injected.mean(dim=(2, 3)))[:, :, None, None]
        return own + self.mix(torch.cat([own, weights * injected], dim=1))


class FilteredConnection(nn.Module):
    """Section 4.2: A = sigmoid(conv([enc, dec])) in [0, 1] per pixel filters the skip feature.

    enc (B, Ce, h, w), dec (B, Cd, h, w) -> (filtered enc (B, Ce, h, w), A (B, 1, h, w))
    """

    def __init__(self, c_enc: int, c_dec: int):
        super().__init__()
        self.attention = nn.Conv2d(c_enc + c_dec, 1, 3, 1, 1)

    def forward(self, enc: torch.Tensor, dec: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        a = torch.sigmoid(self.attention(torch.cat([enc, dec], dim=1)))
        return enc * a, a


def _injection_levels(mode: str) -> tuple[int, ...]:
    return {"last3": (8, 4, 1), "vector": (1,), "none": (), "full": (-1,)}[mode]


class AttributeRefiner(nn.Module):
    """The attribute-refining network phi (section 4.2) for one output size R.

    A U-Net on the canonical map upsampled to R.  Injection adds target-photo features at the
    levels the variant names (paper: 8x8, 4x4 and 1x1); skips pass through filtered connections.
    The head predicts a residual (zero at initialisation) on the canonical map in atanh space, so
    stage 2 starts from d_t = d_c, a_t = a_c.

    canonical (B, cin, R, R) in [-1, 1], injected dict from :class:`InjectionEncoder`
    -> refined (B, cin, R, R) in [-1, 1], list of attention masks.
    """

    def __init__(self, cin: int, size: int, cfg: NetworkConfig):
        super().__init__()
        nf, zdim = cfg.nf, cfg.zdim
        self.size = size
        self.scale = cfg.refine_residual_scale
        n_down = int(math.log2(size // 8))  # R -> 8
        top = nf * cfg.refiner_max_mult
        enc_ch = [min(nf * 2**i, top) for i in range(n_down)] + [top]  # last: 8 -> 4
        self.enc_sizes = [size // 2 ** (i + 1) for i in range(n_down + 1)]  # ..., 8, 4
        self.enc = nn.ModuleList()
        c = cin
        for i, ch in enumerate(enc_ch):
            self.enc.append(_down(c, ch, norm=i > 0))
            c = ch
        self.bottleneck = nn.Sequential(nn.Conv2d(c, zdim, 4, 1, 0), nn.LeakyReLU(0.2, inplace=True))
        levels = _injection_levels(cfg.injection)
        inj_ch = {32: nf, 16: nf * 2, 8: nf * 4, 4: nf * 8, 1: zdim}
        self.inject = nn.ModuleDict()
        for s, ch in zip(self.enc_sizes + [1], enc_ch + [zdim], strict=True):
            source = s if levels != (-1,) else min(inj_ch, key=lambda k: abs(k - s))  # nearest delta^t level
            if s in levels or levels == (-1,):
                self.inject[str(s)] = ChannelSelect(inj_ch[source], ch)
        self.inject_source = {
            s: (s if levels != (-1,) else min(inj_ch, key=lambda k: abs(k - s))) for s in self.enc_sizes + [1]
        }
        self.filtered = cfg.filtered_connection
        self.dec_first = nn.Sequential(nn.ConvTranspose2d(zdim, enc_ch[-1], 4, 1, 0), nn.ReLU(inplace=True))
        self.dec = nn.ModuleList()
        self.gates = nn.ModuleList()
        c_dec = enc_ch[-1]
        # decoder level j goes from enc_sizes[-1-j] to enc_sizes[-2-j] (or R at the end)
        for j in range(len(enc_ch)):
            skip_ch = enc_ch[-1 - j]
            out_ch = enc_ch[-2 - j] if j + 1 < len(enc_ch) else nf
            self.gates.append(FilteredConnection(skip_ch, c_dec) if self.filtered else nn.Identity())
            self.dec.append(_up(c_dec + skip_ch, out_ch))
            c_dec = out_ch
        self.head = nn.Conv2d(c_dec + cin, cin, 3, 1, 1)
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)

    def _inject(self, size: int, own: torch.Tensor, injected: dict[int, torch.Tensor] | None) -> torch.Tensor:
        key = str(size)
        if injected is None or key not in self.inject:
            return own
        return self.inject[key](injected[self.inject_source[size]], own)

    def forward(self, canonical: torch.Tensor, injected: dict[int, torch.Tensor] | None):
        skips = []
        x = canonical
        for stage, s in zip(self.enc, self.enc_sizes, strict=True):
            x = self._inject(s, stage(x), injected)
            skips.append(x)
        code = self._inject(1, self.bottleneck(x), injected)
        y = self.dec_first(code)
        attention = []
        for j, (gate, up) in enumerate(zip(self.gates, self.dec, strict=True)):
            skip = skips[-1 - j]
            if self.filtered:
                skip, a = gate(skip, y)
                attention.append(a)
            y = up(torch.cat([y, skip], dim=1))
        delta = self.head(torch.cat([y, canonical], dim=1))
        base = torch.atanh(canonical.clamp(-0.999, 0.999))
        return torch.tanh(base + self.scale * delta), attention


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
        self.encoders = nn.ModuleList([first] + [_down(a, b) for a, b in zip(chans, chans[1:], strict=False)])
        self.weights = nn.ModuleList([nn.Conv2d(ch, ch, 1) for ch in chans])
        self.ups = nn.ModuleList([_up(chans[i + 1], chans[i]) for i in range(3)])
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
