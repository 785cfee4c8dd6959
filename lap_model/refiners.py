"""The personalisation networks of LAP (paper section 4.2): the target photo's encoder delta^t, attribute
injection's channel selection, the filtered connection, and the attribute-refining U-Net phi, one per
target size.  Their building blocks come from :mod:`lap_model.networks`.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from .config import NetworkConfig
from .networks import down_block, up_block


class InjectionEncoder(nn.Module):
    """delta^t: encodes the target photo into the features that attribute injection may use.

    (B, 3, 64, 64) -> {32: (B, nf, 32, 32), 16: ..., 8: (B, 4nf, 8, 8), 4: (B, 8nf, 4, 4), 1: (B, zdim, 1, 1)}
    """

    def __init__(self, nf: int, zdim: int):
        super().__init__()
        self.d32, self.d16 = down_block(3, nf), down_block(nf, nf * 2)
        self.d8, self.d4 = down_block(nf * 2, nf * 4), down_block(nf * 4, nf * 8)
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
            self.enc.append(down_block(c, ch, norm=i > 0))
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
            self.dec.append(up_block(c_dec + skip_ch, out_ch))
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
