"""Normals and Lambertian shading (Unsup3D section 3.1), with physically oriented vectors.

Sign convention.  Unsup3D computes normals as ``tu x tv``, which for a face seen from the front point *away*
from the camera (+z), and pairs them with a light vector d = normalize(lx, ly, 1) that also points away from
the camera.  Here both are negated so that they mean what a 3D package expects, in the camera convention of
``results.py`` (x right, y down, +z away from the camera):

* normals point out of the surface, towards the camera: a frontal face has normal (0, 0, -1);
* the light direction L points from the surface towards the light: L = -d = normalize(-lx, -ly, -1).

The shading ``relu(n . L)`` is therefore exactly Unsup3D's ``relu(n_unsup3d . d)``.  Unsup3D's frontal light
d = (0, 0, 1) is L = (0, 0, -1) here: the light sits behind the camera and lights a frontal face fully.  A
Blender sun must shine along -L (from the light onto the face).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor

from ..config import RendererConfig
from .camera import depth_to_points, focal_length

NORMAL_EPS = 1e-7  # Unsup3D's epsilon in the normalisation; keeps the gradient finite on flat pixels


def depth_to_normals(depth: Tensor, fov_deg: float) -> Tensor:
    """Unit surface normals of a depth map, from central differences of its 3D points.

    depth: [B, H, W].  Returns [B, H, W, 3], pointing towards the camera (negative z for a frontal surface).
    As in Unsup3D's ``get_normal_from_depth`` the one-pixel border, which has no central difference, gets
    the frontal normal (0, 0, -1).
    """
    # Differences are taken in pixel units (points times f): at 256 px the raw metric differences are
    # ~1e-3, their cross product ~1e-7, and Unsup3D's epsilon would visibly shorten the "unit" normals.
    points = depth_to_points(depth, fov_deg) * focal_length(depth.shape[-1], fov_deg)
    x, y, z = points.unbind(-1)  # [B, H, W] each: plain elementwise planes are much faster than linalg.cross

    def along_u(c: Tensor) -> Tensor:  # towards +x (image right)
        return c[:, 1:-1, 2:] - c[:, 1:-1, :-2]

    def along_v(c: Tensor) -> Tensor:  # towards +y (image down)
        return c[:, 2:, 1:-1] - c[:, :-2, 1:-1]

    (ux, uy, uz), (vx, vy, vz) = (along_u(c) for c in (x, y, z)), (along_v(c) for c in (x, y, z))
    # v x u = -(u x v): the normal that faces the camera.
    inner = (vy * uz - vz * uy, vz * ux - vx * uz, vx * uy - vy * ux)
    # The border gets the frontal normal (0, 0, -1).
    nx, ny, nz = (F.pad(c, (1, 1, 1, 1), value=pad) for c, pad in zip(inner, (0.0, 0.0, -1.0), strict=True))
    length = (nx.square() + ny.square() + nz.square()).sqrt() + NORMAL_EPS
    return torch.stack([nx / length, ny / length, nz / length], dim=-1)


def light_from_raw(light: Tensor, cfg: RendererConfig) -> tuple[Tensor, Tensor, Tensor]:
    """Light parameters from the raw (tanh) output of the lighting network.

    light: [B, 4] in [-1, 1].  Returns (ambient [B, 1], diffuse [B, 1], direction [B, 3]) with
    ambient = l0 / 2 + 0.5, diffuse = l1 / 2 + 0.5 (both in [0, 1]) and
    direction = -normalize(l2 * r, l3 * r, 1), r = ``cfg.light_xy_range``: the unit vector in camera space
    from the surface towards the light (see the module docstring; Unsup3D's d is -direction).
    """
    ambient = light[:, 0:1] / 2 + 0.5
    diffuse = light[:, 1:2] / 2 + 0.5
    unsup3d_d = torch.cat([light[:, 2:4] * cfg.light_xy_range, torch.ones_like(light[:, :1])], dim=1)
    direction = -unsup3d_d / unsup3d_d.square().sum(1, keepdim=True).sqrt()
    return ambient, diffuse, direction


def lambertian_shading(normals: Tensor, ambient: Tensor, diffuse: Tensor, direction: Tensor) -> Tensor:
    """ambient + diffuse * relu(n . L).  normals [B, H, W, 3]; ambient, diffuse [B, 1]; direction [B, 3].

    Returns [B, 1, H, W].
    """
    cosine = (normals * direction.view(-1, 1, 1, 3)).sum(-1).clamp(min=0)
    return ambient.view(-1, 1, 1, 1) + diffuse.view(-1, 1, 1, 1) * cosine.unsqueeze(1)


def shade(
    albedo: Tensor, normals: Tensor, ambient: Tensor, diffuse: Tensor, direction: Tensor
) -> tuple[Tensor, Tensor]:
    """Shade an albedo map (Unsup3D: image = (albedo / 2 + 0.5) * shading * 2 - 1).

    albedo: [B, 3, H, W] in [-1, 1]; normals: [B, H, W, 3]; ambient, diffuse: [B, 1]; direction: [B, 3]
    (towards the light).  Returns (image [B, 3, H, W], about [-1, 1] but brighter where shading > 1,
    shading [B, 1, H, W]).
    """
    shading = lambertian_shading(normals, ambient, diffuse, direction)
    return (albedo / 2 + 0.5) * shading * 2 - 1, shading
