"""Depth map -> displaced grid mesh (vertices, quads, UVs), and a fast OBJ/MTL writer.

The mesh is the depth map back-projected through the model's pinhole camera (the convention of
:mod:`lap_model.results`), so it keeps the face's true proportions, then scaled uniformly about the
camera centre so the face is about ``face_width`` units (metres) across:

    scale = face_width / (FRAMING_OVAL_WIDTH * frame_width(median depth))
    frame_width(z) = 2 * z * tan(fov / 2)   (the span of the pixel centres at depth z)

``camera.FRAMING_OVAL_WIDTH`` (0.75) is the share of the crop width the face oval takes under the
framing rule of :mod:`lap_model.camera`, so the rule depends neither on the mask nor on the predicted
shape.  The scaling
is about the camera centre, so the scaled mesh still projects exactly onto the photo.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from .camera import FRAMING_OVAL_WIDTH, focal_length, tan_half_fov
from .errors import LapError
from .memo import by_content
from .results import MeshArrays


def back_project(depth: np.ndarray, fov_deg: float, lines: np.ndarray | None = None) -> np.ndarray:
    """(R, R) depth -> (R, R, 3) camera-space points: ((u - c) / f * z, (v - c) / f * z, z).

    With ``lines`` (sampled pixel rows = columns), only those points: (len(lines), len(lines), 3).
    """
    size = depth.shape[0]
    c, f = (size - 1) / 2.0, focal_length(size, fov_deg)
    lines = np.arange(size) if lines is None else lines
    z = depth[np.ix_(lines, lines)].astype(np.float64)
    ray = (lines - c) / f
    return np.stack([ray[None, :] * z, ray[:, None] * z, z], axis=-1)


def face_model_width(median_depth: float, fov_deg: float) -> float:
    """The face oval's width in model units at ``median_depth`` (the framing rule of lap_model.camera)."""
    return FRAMING_OVAL_WIDTH * 2.0 * float(median_depth) * tan_half_fov(fov_deg)


def face_scale(depth: np.ndarray, valid: np.ndarray, fov_deg: float, face_width: float) -> float:
    """The uniform scale that makes the face ``face_width`` across (rule in the module docstring)."""
    return face_width / face_model_width(float(np.median(depth[valid])), fov_deg)


def _grid_lines(size: int, step: int) -> np.ndarray:
    """Sampled rows (or columns): every ``step``-th, and always the last, so the mesh keeps its extent."""
    lines = np.arange(0, size, step)
    return lines if lines[-1] == size - 1 else np.append(lines, size - 1)


def _grid_quads(rows: int, cols: int) -> np.ndarray:
    """(F, 4) quads of a rows x cols vertex grid, counter-clockwise seen from the camera (image y down)."""
    index = np.arange(rows * cols).reshape(rows, cols)
    top_left, top_right = index[:-1, :-1], index[:-1, 1:]
    bottom_left, bottom_right = index[1:, :-1], index[1:, 1:]
    # On screen (y down) TL -> BL -> BR -> TR turns counter-clockwise; its normal points to -z, at the camera.
    return np.stack([top_left, bottom_left, bottom_right, top_right], axis=-1).reshape(-1, 4)


def _mesh_pixels(depth: np.ndarray, mask: np.ndarray | None, step: int) -> np.ndarray:
    """(R, R) bool: the pixels of ``depth`` that may make a vertex (finite, positive, inside ``mask``);
    ValueError for a map that is not square, a bad ``step`` or mask, LapError when no pixel is left."""
    if depth.ndim != 2 or depth.shape[0] != depth.shape[1] or depth.shape[0] < 2:
        raise ValueError(f"depth must be a square (R, R) map with R >= 2, not {depth.shape}")
    if step < 1:
        raise ValueError(f"step must be >= 1, not {step}")
    valid = np.isfinite(depth) & (depth > 0)
    if mask is not None:
        if mask.shape != depth.shape:
            raise ValueError(f"mask shape {mask.shape} differs from depth shape {depth.shape}")
        valid &= mask.astype(bool)
    if not valid.any():
        raise LapError("the depth map has no valid pixel to build a mesh from")
    return valid


def depth_to_mesh(
    depth: np.ndarray,
    fov_deg: float,
    mask: np.ndarray | None = None,
    face_width: float = 0.2,
    step: int = 1,
) -> MeshArrays:
    """A quad mesh of the (R, R) ``depth`` map seen by the model's camera with field of view ``fov_deg``.

    Pixels outside ``mask``, NaN or non-positive depths make no vertex; a quad touching one is dropped,
    and vertices no quad uses are dropped too.  ``step`` keeps every step-th row and column.
    UVs address the R x R albedo image at pixel centres, (0, 0) at its bottom-left.
    ``grid_index`` is each vertex's index in the flattened R x R pixel grid (``grid_shape``).
    """
    depth = np.asarray(depth)
    valid = _mesh_pixels(depth, mask, step)
    size = depth.shape[0]
    lines = _grid_lines(size, step)
    rows_grid, cols_grid = np.meshgrid(lines, lines, indexing="ij")
    pixel_index = (rows_grid * size + cols_grid).ravel()
    safe_depth = np.where(valid, depth, 1.0)
    points = back_project(safe_depth, fov_deg, lines).reshape(-1, 3)
    point_valid = valid.ravel()[pixel_index]

    quads = _grid_quads(len(lines), len(lines))
    quads = quads[point_valid[quads].all(axis=1)]
    used = np.zeros(len(points), dtype=bool)
    used[quads.ravel()] = True
    new_index = np.cumsum(used) - 1  # old vertex index -> index among the kept vertices

    scale = face_scale(depth, valid, fov_deg, face_width)
    kept_pixels = pixel_index[used]
    u, v = kept_pixels % size, kept_pixels // size
    uvs = np.stack([(u + 0.5) / size, 1.0 - (v + 0.5) / size], axis=-1)
    return MeshArrays(
        vertices=(points[used] * scale).astype(np.float32),
        quads=new_index[quads].astype(np.int32),
        uvs=uvs.astype(np.float32),
        grid_index=kept_pixels.astype(np.int64),
        grid_shape=(size, size),
        scale=float(scale),
    )


def to_asset_frame(mesh: MeshArrays, pivot: float) -> MeshArrays:
    """The mesh in the OBJ/glTF convention: +Y up, the face looking along +Z, origin on the optical
    axis at depth ``pivot`` (mesh units; the exports use the canonical rotation centre, the origin
    of the Blender scene, so the CLI's asset and the add-on's exports coincide).  A 180-degree turn
    about X (x, -y, -z), so windings stay valid."""
    vertices = mesh.vertices.astype(np.float64)
    pivot = float(pivot)
    turned = np.stack([vertices[:, 0], -vertices[:, 1], pivot - vertices[:, 2]], axis=-1)
    return replace(mesh, vertices=turned.astype(np.float32))


def obj_text(mesh: MeshArrays, mtl_name: str, material: str = "face") -> str:
    """The OBJ file as one string.  Each block is formatted by a single C-level ``%`` over the whole
    array (no Python loop per vertex), which is what makes a 256 x 256 mesh take milliseconds."""
    vertices, uvs = mesh.vertices.astype(np.float64), mesh.uvs.astype(np.float64)
    faces = mesh.quads.astype(np.int64) + 1  # OBJ indices start at 1; v and vt share the index
    header = f"# LAP Face mesh: {len(vertices)} vertices, {len(faces)} quads\nmtllib {mtl_name}\n"
    v_block = ("v %.6f %.6f %.6f\n" * len(vertices)) % tuple(vertices.ravel().tolist())
    vt_block = ("vt %.6f %.6f\n" * len(uvs)) % tuple(uvs.ravel().tolist())
    f_block = ("f %d/%d %d/%d %d/%d %d/%d\n" * len(faces)) % tuple(
        np.repeat(faces, 2, axis=1).ravel().tolist()
    )
    return header + v_block + vt_block + f"usemtl {material}\ns 1\n" + f_block


def mtl_text(texture_name: str, material: str = "face") -> str:
    # Kd 1 so the texture shows as it is; no specular: the albedo is diffuse by construction.
    return f"newmtl {material}\nKa 0 0 0\nKd 1 1 1\nKs 0 0 0\nNs 0\nd 1\nillum 1\nmap_Kd {texture_name}\n"


def write_obj(
    path, mesh: MeshArrays, mtl_name: str, texture_name: str, *, overwrite: bool = False
) -> tuple[Path, Path]:
    """Write ``path`` (OBJ) and ``mtl_name`` beside it (MTL with ``map_Kd texture_name``).

    The mesh is written as given (use :func:`to_asset_frame` first for a +Y-up asset).  Refuses to
    replace an existing file unless ``overwrite``.  Returns both paths.
    """
    obj_path = Path(path)
    mtl_path = obj_path.parent / mtl_name
    for target in (obj_path, mtl_path):
        if target.exists() and not overwrite:
            raise LapError(f"{target}: already exists (pass overwrite=True / --overwrite to replace it)")
    obj_path.write_text(obj_text(mesh, mtl_name))
    mtl_path.write_text(mtl_text(texture_name))
    return obj_path, mtl_path


# ---------------------------------------------------------------------------------------------------
# The artist-ready mesh: smooth surface, oval rim, optional closed back

DEFAULT_THICKNESS = 0.25  # closed mesh: depth of the back behind the face, as a share of the face width


@by_content  # the same grid for every photo at one resolution and density
def _oval_grid(resolution: int, density: int, oval) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertex positions (u, v) in canonical R-pixels of a density^2 grid (pixel areas aligned, like the
    texture), their oval radius r (1 on the rim), and the quads that have a corner inside the oval."""
    cx, cy, ax, ay = oval
    lines = (np.arange(density, dtype=np.float64) + 0.5) * resolution / density - 0.5
    v, u = np.meshgrid(lines, lines, indexing="ij")
    r = np.sqrt(((u - cx) / ax) ** 2 + ((v - cy) / ay) ** 2).ravel()
    quads = _grid_quads(density, density)
    quads = quads[(r[quads] < 1.0).any(axis=1)]
    return np.stack([u.ravel(), v.ravel()], axis=-1), r, quads


def _snap_to_rim(uv: np.ndarray, r: np.ndarray, oval) -> np.ndarray:
    """Vertices outside the oval moved radially onto it: the rim follows the ellipse, no stair-steps."""
    centre = np.array(oval[:2])
    outside = r >= 1.0
    moved = uv.copy()
    moved[outside] = centre + (uv[outside] - centre) / r[outside, None]
    return moved


def _sample(depth: np.ndarray, uv: np.ndarray) -> np.ndarray:
    import cv2

    count = len(uv)
    side = int(np.ceil(np.sqrt(count)))  # remap wants an image-shaped map (rows and cols < 32767)
    maps = np.zeros((side * side, 2), np.float32)
    maps[:count] = uv
    maps = maps.reshape(side, side, 2)
    out = cv2.remap(depth.astype(np.float32), maps[..., 0], maps[..., 1], cv2.INTER_CUBIC,
                    borderMode=cv2.BORDER_REPLICATE)
    return out.reshape(-1)[:count].astype(np.float64)


def _relaxed_depth(base: np.ndarray, uv: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Depth at each vertex, relaxed towards a smooth shell in the rim band; and the feather weight
    (the same rule as :func:`lap_model.surface.relaxed_grid`, which the photo texture is made on)."""
    from .surface import rim_feather, smooth_shell

    feather = rim_feather(r)
    z = feather * _sample(base, uv) + (1 - feather) * _sample(smooth_shell(base), uv)
    return z, feather


def _points(uv: np.ndarray, z: np.ndarray, resolution: int, fov_deg: float) -> np.ndarray:
    c, f = (resolution - 1) / 2.0, focal_length(resolution, fov_deg)
    return np.stack([(uv[:, 0] - c) / f * z, (uv[:, 1] - c) / f * z, z], axis=-1)


def _boundary_edges(quads: np.ndarray) -> np.ndarray:
    """(E, 2) directed edges used by exactly one quad, in that quad's winding."""
    edges = np.stack([quads, np.roll(quads, -1, axis=1)], axis=-1).reshape(-1, 2)
    key = np.sort(edges, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return edges[counts[inverse.ravel()] == 1]


def _close(points: np.ndarray, quads: np.ndarray, thickness: float) -> tuple[np.ndarray, np.ndarray]:
    """A solidified copy: the back is the front pushed ``thickness`` further along each camera ray (so
    the silhouette from the camera is kept), faces reversed, and the rim stitched with side quads."""
    n = len(points)
    back = points * ((points[:, 2] + thickness) / points[:, 2])[:, None]
    rim = _boundary_edges(quads)
    a, b = rim[:, 0], rim[:, 1]
    sides = np.stack([b, a, a + n, b + n], axis=1)
    faces = np.concatenate([quads, quads[:, ::-1] + n, sides])
    return np.concatenate([points, back]), faces


def face_mesh(
    depth: np.ndarray,
    fov_deg: float,
    face: np.ndarray,
    density: int | None = None,
    closed: bool = False,
    face_width: float = 0.2,
) -> MeshArrays:
    """The artist-ready face mesh of the (R, R) personalised depth, cut along the face oval.

    The depth is filled outside the face and destriped (:mod:`lap_model.surface`), then sampled
    bicubically at a ``density`` x ``density`` vertex grid (default R).  The rim follows the oval fitted
    to ``face`` (the canonical face prior) exactly; the relief relaxes towards a smooth shell over the
    rim band (``feather``).  ``closed`` adds a back and stitched sides.  Positions stay float end to end.
    UVs address the canonical frame as the texture does (any texture size).
    """
    from .surface import face_oval, surface_depth

    depth = np.asarray(depth, dtype=np.float32)
    resolution = depth.shape[0]
    density = resolution if density is None else int(density)
    if density < 4:
        raise ValueError(f"density must be >= 4 vertices per side, not {density}")
    oval = face_oval(np.asarray(face, bool))
    grid_uv, r, quads = _oval_grid(resolution, density, oval)
    if len(quads) == 0:
        raise LapError("the face oval holds no mesh quad")
    used = np.flatnonzero(np.bincount(quads.ravel(), minlength=len(grid_uv)))  # np.unique's, without a sort
    remap = np.full(len(grid_uv), -1, np.int64)
    remap[used] = np.arange(len(used))
    uv = _snap_to_rim(grid_uv[used], r[used], oval)
    z, feather = _relaxed_depth(surface_depth(depth, face), uv, r[used])
    points, quads = _points(uv, z, resolution, fov_deg), remap[quads]
    width = face_model_width(float(np.median(z)), fov_deg)
    scale = face_width / width
    uvs = np.stack([(uv[:, 0] + 0.5) / resolution, 1.0 - (uv[:, 1] + 0.5) / resolution], axis=-1)
    if closed:
        points, quads = _close(points, quads, DEFAULT_THICKNESS * width)
        uvs, used = np.concatenate([uvs, uvs]), np.tile(used, 2)
        feather = np.concatenate([feather, np.zeros_like(feather)])
    return MeshArrays(
        vertices=(points * scale).astype(np.float32),
        quads=quads.astype(np.int32),
        uvs=uvs.astype(np.float32),
        grid_index=used.astype(np.int64), grid_shape=(density, density),
        feather=feather.astype(np.float32), scale=float(scale),
    )
