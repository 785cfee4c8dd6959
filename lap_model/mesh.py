"""Depth map -> displaced grid mesh (vertices, quads, UVs), and a fast OBJ/MTL writer.

The mesh is the depth map back-projected through the model's pinhole camera (the convention of
:mod:`lap_model.results`), so it keeps the face's true proportions, then scaled uniformly about the
camera centre so the face is about ``face_width`` units (metres) across:

    scale = face_width / (FACE_FRACTION * frame_width(median depth))
    frame_width(z) = 2 * z * tan(fov / 2)   (the span of the pixel centres at depth z)

``FACE_FRACTION`` (0.75) is the share of the crop width the face oval takes under the crop rule of
docs/reconstruct.md, so the rule depends neither on the mask nor on the predicted shape.  The scaling
is about the camera centre, so the scaled mesh still projects exactly onto the photo.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import LapError
from .results import MeshArrays

FACE_FRACTION = 0.75  # the face oval spans this share of the crop width (docs/reconstruct.md)


def focal_length(size: int, fov_deg: float) -> float:
    """Focal length in pixels of the model's camera for an image of ``size`` pixels."""
    return (size - 1) / (2.0 * np.tan(np.radians(fov_deg) / 2.0))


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


def face_scale(depth: np.ndarray, valid: np.ndarray, fov_deg: float, face_width: float) -> float:
    """The uniform scale that makes the face ``face_width`` across (rule in the module docstring)."""
    median_depth = float(np.median(depth[valid]))
    frame_width = 2.0 * median_depth * np.tan(np.radians(fov_deg) / 2.0)
    return face_width / (FACE_FRACTION * frame_width)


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
    if depth.ndim != 2 or depth.shape[0] != depth.shape[1] or depth.shape[0] < 2:
        raise ValueError(f"depth must be a square (R, R) map with R >= 2, not {depth.shape}")
    if step < 1:
        raise ValueError(f"step must be >= 1, not {step}")
    size = depth.shape[0]
    valid = np.isfinite(depth) & (depth > 0)
    if mask is not None:
        if mask.shape != depth.shape:
            raise ValueError(f"mask shape {mask.shape} differs from depth shape {depth.shape}")
        valid &= mask.astype(bool)
    if not valid.any():
        raise LapError("the depth map has no valid pixel to build a mesh from")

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
    )


def to_asset_frame(mesh: MeshArrays) -> MeshArrays:
    """The mesh in the OBJ/glTF convention: +Y up, the face looking along +Z, origin on the optical
    axis at the face's median depth.  A 180-degree turn about X (x, -y, -z), so windings stay valid."""
    vertices = mesh.vertices.astype(np.float64)
    pivot = float(np.median(vertices[:, 2]))
    turned = np.stack([vertices[:, 0], -vertices[:, 1], pivot - vertices[:, 2]], axis=-1)
    return MeshArrays(turned.astype(np.float32), mesh.quads, mesh.uvs, mesh.grid_index, mesh.grid_shape)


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
