"""Image formation of the synthetic photos, and their ground truth.

Camera and pose: those of :mod:`lap_model.camera` (fov 10 deg, +Z forward, x right, y down;
p' = R (p - o) + o + T with o = (0, 0, 1) and R = Rz(roll) Ry(yaw) Rx(pitch)).

Colour = albedo x (ambient x AO + diffuse x max(0, n.l) x shadow x sqrt(AO)) x light colour
+ Blinn-Phong highlight.  The first factor is the Lambertian model LAP fits; ambient occlusion,
soft cast shadows (a shadow map), the highlight and the light's colour are what it cannot explain.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .. import face_mesh as lm
from ..camera import pixels_to_points, project
from ..raster import Fragments, box_downsample, rasterize
from .texture import REGION_BACKGROUND
from .topology import Topology, head_topology, vertex_normals

SHADOW_MAP_SIZE = 48
SHADOW_NORMAL_OFFSET = 1.5  # shadow-map texels
SHADOW_BIAS = 0.004  # model units (~4 mm on a real head): keeps lit surfaces from shadowing themselves


@dataclass(frozen=True)
class Lighting:
    ambient: float
    diffuse: float
    direction: np.ndarray  # (3,) unit, camera space, from the surface toward the light
    colour: np.ndarray  # (3,) multiplies everything (white balance)
    specular: float
    shininess: float
    shadow_softness: float  # blur of the shadow edge, output pixels; 0 = no cast shadows
    ao_strength: float


@dataclass(frozen=True)
class SurfaceLook:
    """What the renderer needs of an identity."""

    textures: np.ndarray  # (3, T, T, 4) float32: albedo RGB and gloss, per material
    labels: np.ndarray  # (3, T, T) uint8 region labels
    ambient_occlusion: np.ndarray  # (G,)


# ---------------------------------------------------------------------------------------------
# Per-sample surface attributes


@dataclass
class Surface:
    """Attributes of the covered samples of a raster, as flat arrays over those samples."""

    where: np.ndarray  # (K,) flat sample indices
    material: np.ndarray  # (K,)
    is_face: np.ndarray  # (K,)
    uv: np.ndarray  # (K, 2)
    normal: np.ndarray  # (K, 3) unit, camera space
    ao: np.ndarray  # (K,)
    depth: np.ndarray  # (K,)


def rasterise_head(vertices_cam: np.ndarray, size: int, subsamples: int,
                   topology: Topology | None = None) -> Fragments:  # fmt: skip
    t = topology or head_topology()
    render = vertices_cam[t.render_source]
    return rasterize(project(render, size), render[:, 2], t.triangles, size, subsamples)


def surface(
    fragments: Fragments, normals: np.ndarray, ao: np.ndarray, topology: Topology | None = None
) -> Surface:
    """Interpolate the attributes of the covered samples; ``normals`` (G, 3) are the geometry's."""
    t = topology or head_topology()
    flat_tri = fragments.triangle.reshape(-1)
    where = np.flatnonzero(flat_tri >= 0)
    tri = flat_tri[where]
    bary = fragments.bary.reshape(-1, 3)[where]
    render_corners = t.triangles[tri]
    corners = t.render_source[render_corners]
    b = [bary[:, i : i + 1] for i in range(3)]
    normal = sum(b[i] * normals[corners[:, i]] for i in range(3))
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    return Surface(
        where=where,
        material=t.material[tri],
        is_face=t.is_face[tri],
        uv=sum(b[i] * t.uv[render_corners[:, i]] for i in range(3)),
        normal=normal,
        ao=sum(b[i][:, 0] * ao[corners[:, i]] for i in range(3)),
        depth=fragments.depth.reshape(-1)[where],
    )


def sample_texture(textures: np.ndarray, material: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear lookup in (M, T, T, C) textures at per-sample materials and uv in [0, 1]."""
    size = textures.shape[1]
    flat = textures.reshape(textures.shape[0] * size * size, textures.shape[-1])
    x = np.clip(uv[:, 0], 0, 1) * (size - 1)
    y = np.clip(uv[:, 1], 0, 1) * (size - 1)
    x0 = np.minimum(x.astype(np.int64), size - 2)
    y0 = np.minimum(y.astype(np.int64), size - 2)
    wx, wy = (x - x0)[:, None], (y - y0)[:, None]
    i00 = (material.astype(np.int64) * size + y0) * size + x0
    top = flat[i00] * (1 - wx) + flat[i00 + 1] * wx
    bottom = flat[i00 + size] * (1 - wx) + flat[i00 + size + 1] * wx
    return top * (1 - wy) + bottom * wy


def nearest_label(labels: np.ndarray, material: np.ndarray, uv: np.ndarray) -> np.ndarray:
    size = labels.shape[1]
    x = np.clip(np.round(uv[:, 0] * (size - 1)).astype(np.int64), 0, size - 1)
    y = np.clip(np.round(uv[:, 1] * (size - 1)).astype(np.int64), 0, size - 1)
    return labels[material, y, x]


def sample_points(surf: Surface, size: int, subsamples: int) -> np.ndarray:
    """Camera-space points of the covered samples, from their depth and pixel rays."""
    rows, cols = np.divmod(surf.where, size * subsamples)
    u = (cols + 0.5) / subsamples - 0.5
    v = (rows + 0.5) / subsamples - 0.5
    return pixels_to_points(np.stack([u, v], axis=1), surf.depth, size)


# ---------------------------------------------------------------------------------------------
# Light


def cast_shadow(
    vertices_cam: np.ndarray,
    points: np.ndarray,
    normals: np.ndarray,
    light: np.ndarray,
    triangles: np.ndarray | None = None,
) -> np.ndarray:
    """Fraction of light reaching each point past the head itself (orthographic shadow map, 2x2 PCF);
    ``triangles`` (T, 3) geometry triangles (default: the canonical template's)."""
    e1 = np.cross(light, [0.0, 1.0, 0.0] if abs(light[1]) < 0.9 else [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    basis = np.stack([e1, np.cross(light, e1)], axis=1)
    plane = vertices_cam @ basis
    lo = plane.min(axis=0)
    scale = (SHADOW_MAP_SIZE - 1) / np.max(plane.max(axis=0) - lo)
    nearest = (vertices_cam @ light).max()
    light_depth = nearest - vertices_cam @ light + 1.0  # positive, larger = farther from the light
    depth_map = rasterize(
        (plane - lo) * scale, light_depth,
        head_topology().geometry_triangles if triangles is None else triangles, SHADOW_MAP_SIZE,
        perspective=False, cull=0,
    ).depth  # fmt: skip
    # Normal-offset lookup: a point lifted off its surface by about a texel cannot be shadowed by
    # the texel it lies in, so lit skin shows no "shadow acne" stripes.
    texel = 1.0 / scale
    cos = np.clip(normals @ light, 0.0, 1.0)
    lifted = points + normals * (SHADOW_NORMAL_OFFSET * texel * (1.0 - cos))[:, None]
    xy = (lifted @ basis - lo) * scale
    depth = nearest - lifted @ light + 1.0
    x0, y0 = np.floor(xy[:, 0]).astype(np.int64), np.floor(xy[:, 1]).astype(np.int64)
    lit = np.zeros(len(points))
    for dx, dy in ((0, 0), (1, 0), (0, 1), (1, 1)):
        ix = np.clip(x0 + dx, 0, SHADOW_MAP_SIZE - 1)
        iy = np.clip(y0 + dy, 0, SHADOW_MAP_SIZE - 1)
        lit += depth <= depth_map[iy, ix] + SHADOW_BIAS + 0.5 * texel
    return lit / 4


def shade(look: SurfaceLook, surf: Surface, points: np.ndarray, light: Lighting, vertices_cam: np.ndarray,
          size: int, subsamples: int, topology: Topology | None = None) -> np.ndarray:  # fmt: skip
    """(K, 3) colours of the covered samples."""
    texel = sample_texture(look.textures, surf.material, surf.uv)
    albedo, gloss = texel[:, :3], texel[:, 3]
    l = light.direction
    lambert = np.maximum(surf.normal @ l, 0.0)
    if light.shadow_softness > 0:
        lit = cast_shadow(
            vertices_cam, points, surf.normal, l, (topology or head_topology()).geometry_triangles
        )
        lit = _blur_samples(lit, surf.where, size * subsamples, light.shadow_softness * subsamples)
    else:
        lit = np.ones(len(points))
    ao = 1 - light.ao_strength * (1 - surf.ao)
    view = -points / np.linalg.norm(points, axis=1, keepdims=True)
    half = view + l
    half /= np.linalg.norm(half, axis=1, keepdims=True)
    highlight = np.maximum(np.sum(surf.normal * half, axis=1), 0.0) ** light.shininess
    highlight *= (lambert > 0) * lit * gloss * light.specular
    shading = light.ambient * ao + light.diffuse * lambert * lit * np.sqrt(ao)
    return (albedo * shading[:, None] + highlight[:, None]) * light.colour


def _blur_samples(values: np.ndarray, where: np.ndarray, grid: int, sigma: float) -> np.ndarray:
    canvas = np.ones(grid * grid, np.float32)
    canvas[where] = values
    canvas = cv2.GaussianBlur(canvas.reshape(grid, grid), (0, 0), max(sigma, 0.3))
    return canvas.reshape(-1)[where].astype(np.float64)


# ---------------------------------------------------------------------------------------------
# Whole images


@dataclass
class Rendered:
    colour: np.ndarray  # (S, S, 3) float32, the head over ``background`` (anti-aliased)
    coverage: np.ndarray  # (S, S) float32, fraction of each pixel the head covers
    depth: np.ndarray  # (S, S) float32, NaN outside the face
    normals: np.ndarray  # (S, S, 3) float32, NaN outside the face
    mask: np.ndarray  # (S, S) bool, the face
    regions: np.ndarray  # (S, S) uint8


def render_head(look: SurfaceLook, vertices_cam: np.ndarray, light: Lighting | None, backdrop: np.ndarray,
                size: int, subsamples: int, topology: Topology | None = None) -> Rendered:  # fmt: skip
    """Render the head over ``backdrop`` ((n S, n S, 3)); ``light=None`` renders the bare albedo.
    ``topology``: the mesh ``vertices_cam`` (G, 3) belong to (default: the canonical template)."""
    normals = vertex_normals(vertices_cam, topology)
    fine = rasterise_head(vertices_cam, size, subsamples, topology)
    surf = surface(fine, normals, look.ambient_occlusion, topology)
    if light is None:
        colour = sample_texture(look.textures, surf.material, surf.uv)[:, :3]
    else:
        colour = shade(
            look, surf, sample_points(surf, size, subsamples), light, vertices_cam, size, subsamples, topology
        )
    grid = size * subsamples
    image = backdrop.reshape(-1, 3).astype(np.float64)
    image[surf.where] = colour
    covered = np.zeros(grid * grid)
    covered[surf.where] = 1.0
    image, covered = image.reshape(grid, grid, 3), covered.reshape(grid, grid)
    if subsamples == 1:
        image = _soften_silhouette(image, covered, backdrop)
    coarse = fine if subsamples == 1 else rasterise_head(vertices_cam, size, 1, topology)
    gt = surf if subsamples == 1 else surface(coarse, normals, look.ambient_occlusion, topology)
    depth, normal_map, mask, regions = _ground_truth(look, gt, size)
    return Rendered(
        colour=box_downsample(image, subsamples).astype(np.float32),
        coverage=box_downsample(covered, subsamples).astype(np.float32),
        depth=depth,
        normals=normal_map,
        mask=mask,
        regions=regions,
    )


def _soften_silhouette(image: np.ndarray, covered: np.ndarray, backdrop: np.ndarray) -> np.ndarray:
    """Without supersampling, blend the head's outline half a pixel into the background.

    The head colour just outside the outline is extrapolated from the inside (normalised blur), so
    the edge is a mix of head and background, as a downsampled photo's would be.
    """
    alpha = cv2.GaussianBlur(covered.astype(np.float32), (3, 3), 0.6)[..., None]
    weight = cv2.GaussianBlur(covered.astype(np.float32), (5, 5), 1.0)[..., None]
    spread = cv2.GaussianBlur((image * covered[..., None]).astype(np.float32), (5, 5), 1.0)
    head = np.where(covered[..., None] > 0, image, spread / np.maximum(weight, 1e-6))
    return head * alpha + backdrop * (1 - alpha)


def _ground_truth(look: SurfaceLook, surf: Surface, size: int):
    """Depth, normals, face mask and region labels at the pixel centres."""
    n = size * size
    face = surf.is_face
    at = surf.where[face]
    depth = np.full(n, np.nan, np.float32)
    depth[at] = surf.depth[face]
    normals = np.full((n, 3), np.nan, np.float32)
    normals[at] = surf.normal[face]
    mask = np.zeros(n, bool)
    mask[at] = True
    regions = np.zeros(n, np.uint8)
    labels = nearest_label(look.labels, surf.material, surf.uv)
    regions[surf.where] = np.where(face, labels, REGION_BACKGROUND)
    return (
        depth.reshape(size, size),
        normals.reshape(size, size, 3),
        mask.reshape(size, size),
        regions.reshape(size, size),
    )


def eye_pixels(vertices_cam: np.ndarray, size: int) -> np.ndarray:
    """(2, 2) pixel positions of the subject's right and left eye centres."""
    right = vertices_cam[list(lm.RIGHT_EYE)].mean(axis=0)
    left = vertices_cam[list(lm.LEFT_EYE)].mean(axis=0)
    return project(np.stack([right, left]), size)
