"""A photo's pose and light in their three forms, and the conversions between them (one home).

* **raw**: what the networks output, tanh values scaled by the camera's ranges
  (:class:`~lap_model.config.RendererConfig`): a view (6,) = angles / range, x, y / range, z / range;
  a light (4,) = ambient and diffuse as 2 x - 1, then the direction's x and y slopes / range.
* **results**: :class:`~lap_model.results.View` (degrees, model units; its z includes a fit's depth
  shift, :attr:`LAPOutput.view_z`) and :class:`~lap_model.results.Light` (ambient, diffuse, a unit
  direction from the surface towards the light).
* **fitted units**: what a test-time fit moves, in the steps of
  :data:`~lap_model.renderer.photometric.FIT_STEPS`.  A view in *view units* is a View's six numbers
  as they are (a raw view under :meth:`RendererConfig.in_view_units`); a light in *slope units* is
  (ambient, diffuse, x slope, y slope) with the direction's z sign kept apart, so that a light from
  behind the surface stays one.

Both test-time fits move lights in slope units (:func:`slopes_of_raw`, :func:`light_of_slopes`,
:func:`shading_of_slopes`).  The collection fit moves raw views in the model's camera with the depth
shift as a sixth value in model units (:func:`raw_with_depth_shift`); ``register_photo`` moves view
units.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from .config import RendererConfig
from .renderer import light_from_raw
from .results import Light, View


def view_of_raw(raw: torch.Tensor, cfg: RendererConfig, z_shift: float = 0.0) -> View:
    """The View of a raw view (6,), plus ``z_shift`` model units of depth (a fit's, ``LAPOutput.view_z``)."""
    raw = raw.detach().float().cpu()
    rotation = tuple(float(v) * cfg.xyz_rotation_range_deg for v in raw[:3])
    translation = (
        float(raw[3]) * cfg.xy_translation_range,
        float(raw[4]) * cfg.xy_translation_range,
        float(raw[5]) * cfg.z_translation_range + z_shift,
    )
    return View(rotation, translation)


def light_of_raw(raw: torch.Tensor, cfg: RendererConfig) -> Light:
    """The Light of a raw light (4,)."""
    ambient, diffuse, direction = light_from_raw(raw[None].float(), cfg)
    return Light(float(ambient[0, 0]), float(diffuse[0, 0]), tuple(float(v) for v in direction[0]))


def raw_with_depth_shift(views: torch.Tensor, cfg: RendererConfig) -> tuple[torch.Tensor, RendererConfig]:
    """(views (N, 6) with their z in model units, the camera whose z range is 1): the collection fit's
    raw views, in which a photo's depth shift is the sixth value's offset (the networks' z range is 0)."""
    views = views.clone()
    views[:, 5] = views[:, 5] * cfg.z_translation_range
    return views, dataclasses.replace(cfg, z_translation_range=1.0)


def view_units(view: View) -> torch.Tensor:
    """(6,) a View in view units: (pitch, yaw, roll) in degrees, then the translation in model units."""
    return torch.tensor([*view.rotation_deg, *view.translation], dtype=torch.float32)


def view_of_units(values: torch.Tensor) -> View:
    """The View of six view-unit values (:func:`view_units`)."""
    numbers = [float(v) for v in values]
    return View(tuple(numbers[:3]), tuple(numbers[3:]))


def light_slopes(light: Light) -> tuple[torch.Tensor, float]:
    """((4,) ambient, diffuse and the direction's x and y slopes, the sign of its z: -1 towards the
    camera, the usual case)."""
    d = np.asarray(light.direction, dtype=np.float64)
    z = max(abs(d[2]), 1e-3)
    values = torch.tensor([light.ambient, light.diffuse, d[0] / z, d[1] / z], dtype=torch.float32)
    return values, -1.0 if d[2] <= 0 else 1.0


def light_of_slopes(values: torch.Tensor, sign: float) -> Light:
    """The Light of slope-unit values (4,) and the z sign of its direction (:func:`light_slopes`);
    ambient and diffuse clipped to [0, 1]."""
    ambient, diffuse, sx, sy = (float(v) for v in values)
    direction = np.array([sx, sy, sign]) * (abs(sign) / np.sqrt(sx * sx + sy * sy + 1.0))
    return Light(float(np.clip(ambient, 0.0, 1.0)), float(np.clip(diffuse, 0.0, 1.0)),
                 tuple(float(v) for v in direction))  # fmt: skip


def slopes_of_raw(raw: torch.Tensor, cfg: RendererConfig) -> torch.Tensor:
    """(N, 4) slope units of raw lights (N, 4).  A raw light's direction always has z sign -1 (it lights
    the surface from the camera's side), and its slopes are minus its raw x, y times the range."""
    ambient, diffuse = raw[:, 0] / 2 + 0.5, raw[:, 1] / 2 + 0.5
    slopes = -raw[:, 2:4] * cfg.light_xy_range
    return torch.cat([ambient[:, None], diffuse[:, None], slopes], 1)


def raw_of_slopes(values: torch.Tensor, cfg: RendererConfig) -> torch.Tensor:
    """(N, 4) raw lights of slope-unit values (N, 4) of z sign -1: the inverse of :func:`slopes_of_raw`."""
    return torch.cat([2 * values[:, :2] - 1, -values[:, 2:4] / cfg.light_xy_range], 1)


def shading_of_slopes(values: torch.Tensor, sign: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(ambient (N, 1), diffuse (N, 1), unit direction (N, 3)) of slope-unit lights (N, 4) whose
    direction has z sign ``sign``, differentiable: what :func:`~lap_model.renderer.light_from_raw`
    gives for raw lights."""
    z = torch.full_like(values[:, :1], sign)
    direction = torch.cat([values[:, 2:4], z], 1)
    return values[:, 0:1], values[:, 1:2], direction / direction.norm(dim=1, keepdim=True)
