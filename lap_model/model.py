"""The LAP model: aggregate an ID-consistent face from N photos, then personalise it to a target.

``LAPModel.forward`` returns a :class:`LAPOutput` and stores nothing on ``self``.
Shapes: B identities, N photos a set (padded sets carry ``set_mask``), S = 64 (the size the
aggregation, view, light and confidence nets see), R = the target size (64, 128 or 256).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .config import SUPPORTED_TARGET_SIZES, ModelConfig, RendererConfig
from .errors import ConfigError
from .model_output import LAPOutput
from .networks import (
    CodeDecoder,
    ConfidenceNet,
    MultiLevelEncoder,
    PixelAlignedResidual,
    VectorEncoder,
    aggregate,
)
from .prior import PIXEL_RESIDUAL_INPUTS, PriorInputs, mean_face_prior, pixel_residual_inputs  # noqa: F401
from .refiners import AttributeRefiner, InjectionEncoder
from .renderer import Renderer
from .renderer.camera import normalise_depth, rescale_depth


def apply_border(depth: torch.Tensor, cfg: RendererConfig) -> torch.Tensor:
    """Unsup3D pins a 2-pixel left/right border to ``border_depth`` so the mesh edge stays behind the face."""
    w = depth.shape[-1]
    border = torch.zeros_like(depth)
    border[..., :2] = 1
    border[..., w - 2 :] = 1
    return depth * (1 - border) + border * cfg.border_depth


def depth_from_raw(raw: torch.Tensor, cfg: RendererConfig) -> torch.Tensor:
    """Unsup3D's depth head: mean-centre the raw map, tanh, rescale, border.  (B, H, W) -> (B, H, W)."""
    centred = raw - raw.flatten(1).mean(1)[:, None, None]
    return apply_border(rescale_depth(torch.tanh(centred), cfg), cfg)


def _scatter(values: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Put the rows computed for the valid photos (M, ...) back into a zero tensor (B*N, ...)."""
    if bool(valid.all()):
        return values
    out = values.new_zeros((valid.shape[0], *values.shape[1:]))
    out[valid] = values
    return out


class LAPModel(nn.Module):
    def __init__(self, cfg: ModelConfig | None = None):
        super().__init__()
        cfg = cfg or ModelConfig()
        self.cfg = cfg
        n = cfg.network
        self.uses_prior = cfg.prior == "landmarks"
        view_residual = self.uses_prior and cfg.landmark_prior.view
        self.view_net = VectorEncoder(6, n.nf, n.zdim, zero_init=view_residual)
        self.light_net = VectorEncoder(4, n.nf, n.zdim)
        self.conf_net = ConfidenceNet(n.nf, n.zdim)
        cin = 5 if self.uses_prior else 3  # the photo, and its prior depth and mask
        self.albedo_encoder = MultiLevelEncoder(n.nf, n.zdim, n.agg_channels, cin)
        self.depth_encoder = MultiLevelEncoder(n.nf, n.zdim, n.agg_channels, cin)
        self.albedo_decoder = CodeDecoder(n.agg_channels, 3, n.nf)
        self.depth_decoder = CodeDecoder(n.agg_channels, 1, n.nf, zero_init=self.uses_prior)
        if self.uses_prior and cfg.landmark_prior.pixel_residual:
            self.pixel_residual = PixelAlignedResidual(PIXEL_RESIDUAL_INPUTS, n.nf)
        self.albedo_injection = InjectionEncoder(n.nf, n.zdim)
        self.depth_injection = InjectionEncoder(n.nf, n.zdim)
        self.albedo_refiners = nn.ModuleDict({str(s): AttributeRefiner(3, s, n) for s in n.target_sizes})
        self.depth_refiners = nn.ModuleDict({str(s): AttributeRefiner(1, s, n) for s in n.target_sizes})
        self.renderer = Renderer(cfg.renderer)

    # groups of parameters, for the training stages of section 4.3
    def aggregation_parameters(self):
        for m in (
            self.view_net,
            self.light_net,
            self.conf_net,
            self.albedo_encoder,
            self.depth_encoder,
            self.albedo_decoder,
            self.depth_decoder,
        ):
            yield from m.parameters()
        if hasattr(self, "pixel_residual"):
            yield from self.pixel_residual.parameters()

    def personalization_parameters(self):
        for m in (self.albedo_injection, self.depth_injection, self.albedo_refiners, self.depth_refiners):
            yield from m.parameters()

    def _check_inputs(self, photos: torch.Tensor, resolution: int, set_mask):
        if photos.dim() != 5 or photos.shape[2] != 3:
            raise ConfigError(f"photos must be (B, N, 3, S, S), got {tuple(photos.shape)}")
        if photos.shape[1] == 0:
            raise ConfigError("a photo set needs at least one photo (N = 0 given)")
        s = self.cfg.network.image_size
        if photos.shape[-2:] != (s, s):
            raise ConfigError(f"photos must be {s}x{s}, got {tuple(photos.shape[-2:])}")
        self.refine_size(resolution)  # ConfigError for a size no refiner serves
        if set_mask is not None and bool((set_mask.sum(1) == 0).any()):
            raise ConfigError("every set needs at least one valid photo (set_mask has an empty row)")

    def _prior_or_mean_face(self, photos: torch.Tensor, prior: PriorInputs | None) -> PriorInputs | None:
        """The prior the networks see: None without the landmark prior, the mean face when none is given."""
        if not self.uses_prior:
            return None
        return mean_face_prior(*photos.shape[:2], photos, self.cfg.renderer) if prior is None else prior

    def _encoder_input(self, photos: torch.Tensor, prior: PriorInputs | None) -> torch.Tensor:
        """(B, N, 3, S, S) -> (B, N, cin, S, S): with the prior, each photo gains its prior depth and mask."""
        if prior is None:
            return photos
        depth = normalise_depth(prior.photo_depth, self.cfg.renderer).clamp(-2, 2)
        return torch.cat([photos, depth[:, :, None], prior.photo_mask[:, :, None] * 2 - 1], dim=2)

    def _canonical_depth(self, raw: torch.Tensor, prior: PriorInputs | None) -> torch.Tensor:
        """The decoder's raw map -> d_c: Unsup3D's head, or the aggregated prior + a tanh residual."""
        if prior is None:
            return depth_from_raw(raw, self.cfg.renderer)
        residual = self.cfg.landmark_prior.depth_residual * torch.tanh(raw)
        return apply_border(prior.depth + residual, self.cfg.renderer)

    def _views(self, flat: torch.Tensor, valid, b: int, n: int, prior: PriorInputs | None) -> torch.Tensor:
        """(B, N, 6) raw views: the view net's, or the landmark pose plus its bounded residual."""
        own = _scatter(self.view_net(flat), valid).view(b, n, 6)
        if prior is None or not self.cfg.landmark_prior.view:
            return own
        return (prior.view + self.cfg.landmark_prior.view_residual * own).clamp(-1, 1)

    def aggregate(self, photos: torch.Tensor, set_mask: torch.Tensor, prior: PriorInputs | None = None,
                  views: torch.Tensor | None = None):  # fmt: skip
        """(B, N, 3, S, S) -> a_c (B, 3, S, S), d_c (B, S, S), weights_albedo, weights_depth (B, N, c).

        ``views`` (B, N, 6), the photos' raw views, feed the pixel-aligned residual (when the model has
        one; the landmark views when None)."""
        b, n = photos.shape[:2]
        valid = set_mask.flatten()
        flat = self._encoder_input(photos, prior).flatten(0, 1)[valid]  # padding is never encoded
        mode = self.cfg.network.aggregation
        xa, wa = (_scatter(t, valid) for t in self.albedo_encoder(flat))
        xd, wd = (_scatter(t, valid) for t in self.depth_encoder(flat))
        code_a, weights_a = aggregate(xa.view(b, n, -1), wa.view(b, n, -1), set_mask, mode)
        code_d, weights_d = aggregate(xd.view(b, n, -1), wd.view(b, n, -1), set_mask, mode)
        albedo = torch.tanh(self.albedo_decoder(code_a))
        raw_depth = self.depth_decoder(code_d)[:, 0]
        if prior is not None and hasattr(self, "pixel_residual"):
            views = prior.view if views is None else views
            inputs = pixel_residual_inputs(photos, prior, views, self.cfg.renderer)
            raw_depth = raw_depth + self.pixel_residual(inputs, set_mask)[:, 0]
        depth = self._canonical_depth(raw_depth, prior)
        return albedo, depth, weights_a, weights_d

    def refine_size(self, resolution: int) -> int:
        """The refiner that serves ``resolution``: its own, or else the largest smaller one, whose
        result is then upsampled (a model trained at 64 px only still answers 128 and 256 px)."""
        sizes = sorted(int(k) for k in self.albedo_refiners)
        if resolution in sizes:
            return resolution
        smaller = [s for s in sizes if s < resolution]
        if resolution in SUPPORTED_TARGET_SIZES and smaller:
            return smaller[-1]
        raise ConfigError(
            f"resolution {resolution} is not supported by this model; choose from "
            f"{sorted(s for s in SUPPORTED_TARGET_SIZES if s >= sizes[0])}"
        )

    def personalize(self, albedo_c, depth_c, target_photo, resolution: int, enabled: bool):
        """(a_c, d_c) at S and the target photo at S -> (a_t (B, 3, R, R), d_t (B, R, R), attention)."""
        size = self.refine_size(resolution)
        albedo_t, depth_t, attention = self._personalize_at(albedo_c, depth_c, target_photo, size, enabled)
        if size != resolution:  # bilinear, as the canonical maps are upsampled (no stair-steps)
            up = lambda x: F.interpolate(x, size=(resolution,) * 2, mode="bilinear", align_corners=True)  # noqa: E731
            depth_norm = up(normalise_depth(depth_t, self.cfg.renderer)[:, None])[:, 0]
            albedo_t = up(albedo_t)
            depth_t = apply_border(rescale_depth(depth_norm, self.cfg.renderer), self.cfg.renderer)
        return albedo_t, depth_t, attention

    def _personalize_at(self, albedo_c, depth_c, target_photo, resolution: int, enabled: bool):
        up = (
            (lambda x: x)
            if resolution == albedo_c.shape[-1]
            else (
                lambda x: F.interpolate(x, size=(resolution, resolution), mode="bilinear", align_corners=True)
            )
        )
        albedo_up = up(albedo_c)
        depth_norm_up = up(normalise_depth(depth_c, self.cfg.renderer)[:, None])
        if not enabled:
            depth = apply_border(rescale_depth(depth_norm_up[:, 0], self.cfg.renderer), self.cfg.renderer)
            return albedo_up, depth, ()
        use_injection = self.cfg.network.injection != "none"
        inj_a = self.albedo_injection(target_photo) if use_injection else None
        inj_d = self.depth_injection(target_photo) if use_injection else None
        key = str(resolution)
        albedo_t, _ = self.albedo_refiners[key](albedo_up, inj_a)
        depth_norm_t, attention = self.depth_refiners[key](depth_norm_up, inj_d)
        depth_t = apply_border(rescale_depth(depth_norm_t[:, 0], self.cfg.renderer), self.cfg.renderer)
        return albedo_t, depth_t, tuple(attention)

    def _render_pair(self, albedo, depth, light, view, out_size=None, flip: bool = True):
        """Render (a, d) and the flipped (a', d') under the same light and view (eqs. 1 and 2).

        ``flip=False`` (inference: only the losses need the flipped branch) renders (a, d) alone and
        returns None for the flipped image; the mask is then the plain branch's."""
        if not flip:
            result = self.renderer.render(albedo, depth, light, view, out_size)
            return result.image, None, result.mask, result
        albedo2 = torch.cat([albedo, albedo.flip(-1)], 0)
        depth2 = torch.cat([depth, depth.flip(-1)], 0)
        result = self.renderer.render(albedo2, depth2, light.repeat(2, 1), view.repeat(2, 1), out_size)
        b = albedo.shape[0]
        image, mask = result.image, result.mask
        return image[:b], image[b:], mask[:b] & mask[b:], result

    def forward(
        self,
        photos: torch.Tensor,
        target_index: int | torch.Tensor = 0,
        set_mask: torch.Tensor | None = None,
        resolution: int = 64,
        personalize: bool = True,
        render_set: bool = True,
        prior: PriorInputs | None = None,
        render_flip: bool = True,
    ) -> LAPOutput:
        """photos (B, N, 3, 64, 64) in [-1, 1]; ``target_index`` (int or (B,) long) picks each set's
        target photo (the losses compare its rebuild with the photo at R; the model needs no more).

        ``render_set`` rebuilds every photo of the set from (a_c, d_c) (stage 1 needs it; inference
        does not).  ``personalize=False`` uses the upsampled canonical maps as the target maps.
        ``prior``: the photos' landmark prior (a model with ``prior="landmarks"`` takes the mean face
        when it is None); ignored by a model without the prior.  ``render_flip=False`` skips the
        flipped rendering of the target, which only the losses use (``target_recon_flip`` is None).
        """
        self._check_inputs(photos, resolution, set_mask)
        b, n = photos.shape[:2]
        if set_mask is None:
            set_mask = torch.ones(b, n, dtype=torch.bool, device=photos.device)
        if isinstance(target_index, int):
            target_index = torch.full((b,), target_index, dtype=torch.long, device=photos.device)
        prior = self._prior_or_mean_face(photos, prior)
        nets = self._photo_nets(photos, set_mask, prior)
        albedo_c, depth_c, weights_a, weights_d = self.aggregate(photos, set_mask, prior, nets["view"])
        recon = self._render_set(albedo_c, depth_c, nets, set_mask) if render_set else (None, None, None)
        target_out = self._target(
            photos, albedo_c, depth_c, nets, target_index, resolution, personalize, render_flip
        )
        return LAPOutput(
            canon_depth=depth_c,
            canon_albedo=albedo_c,
            weights_albedo=weights_a,
            weights_depth=weights_d,
            photo_weights=0.5 * (weights_a.mean(-1) + weights_d.mean(-1)),
            view=nets["view"],
            light=nets["light"],
            conf=nets["conf"],
            conf_struct=nets["conf_struct"],
            recon=recon[0],
            recon_flip=recon[1],
            recon_mask=recon[2],
            target_index=target_index,
            **target_out,
        )

    def _photo_nets(self, photos: torch.Tensor, set_mask, prior: PriorInputs | None) -> dict:
        """Each photo's own view (B, N, 6), light (B, N, 4), confidence (B, N, 2, S, S) and structural
        confidence (B, N, 2, S/4, S/4); padded photos cost nothing and their outputs stay zero."""
        b, n, _, s, _ = photos.shape
        valid = set_mask.flatten()
        flat = photos.flatten(0, 1)[valid]
        conf, conf_struct = (_scatter(t, valid) for t in self.conf_net(flat))
        return {
            "view": self._views(flat, valid, b, n, prior),
            "light": _scatter(self.light_net(flat), valid).view(b, n, 4),
            "conf": conf.view(b, n, 2, s, s),
            "conf_struct": conf_struct.view(b, n, 2, s // 4, s // 4),
        }

    def _render_set(self, albedo_c, depth_c, nets: dict, set_mask):
        """Every valid photo rebuilt from (a_c, d_c) and its flipped twin under the photo's light and
        view (eqs. 1 and 2): (recon, recon_flip (B, N, 3, S, S), recon_mask (B, N, S, S))."""
        b, n = set_mask.shape
        s = albedo_c.shape[-1]
        valid = set_mask.flatten()
        rep = lambda x: x[:, None].expand(b, n, *x.shape[1:]).flatten(0, 1)[valid]  # noqa: E731
        light, view = nets["light"].flatten(0, 1)[valid], nets["view"].flatten(0, 1)[valid]
        recon, recon_flip, recon_mask, _ = self._render_pair(rep(albedo_c), rep(depth_c), light, view)
        return (
            _scatter(recon, valid).view(b, n, 3, s, s),
            _scatter(recon_flip, valid).view(b, n, 3, s, s),
            _scatter(recon_mask, valid).view(b, n, s, s),
        )

    def _target(self, photos, albedo_c, depth_c, nets: dict, target_index, resolution: int,
                personalize: bool, render_flip: bool) -> dict:  # fmt: skip
        """The target branch: (a_t, d_t) refined at R, rendered under the target photo's light and view;
        the ``target_*`` fields (and ``attention``) of :class:`LAPOutput`."""
        b, s = photos.shape[0], photos.shape[-1]
        pick = torch.arange(b, device=photos.device)
        albedo_t, depth_t, attention = self.personalize(
            albedo_c, depth_c, photos[pick, target_index], resolution, personalize
        )
        view_t, light_t = nets["view"][pick, target_index], nets["light"][pick, target_index]
        recon, recon_flip, mask, result = self._render_pair(
            albedo_t, depth_t, light_t, view_t, resolution, render_flip
        )
        conf, conf_struct = nets["conf"][pick, target_index], nets["conf_struct"][pick, target_index]
        if resolution != s:
            conf = F.interpolate(conf, size=(resolution, resolution), mode="bilinear", align_corners=False)
            conf_struct = F.interpolate(
                conf_struct, size=(resolution // 4,) * 2, mode="bilinear", align_corners=False
            )
        return {
            "target_depth": depth_t,
            "target_albedo": albedo_t,
            "target_normal": result.normals[:b],
            "target_shading": result.shading[:b],
            "target_view": view_t,
            "target_light": light_t,
            "target_conf": conf,
            "target_conf_struct": conf_struct,
            "target_recon": recon,
            "target_recon_flip": recon_flip,
            "target_mask": mask,
            "target_view_depth": result.view_depth[:b],
            "attention": attention,
        }
