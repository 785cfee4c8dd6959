"""Write one :class:`~lap_model.results.Reconstruction` as a face asset folder.

    mesh.obj + mesh.mtl   the personalised depth d_t as a quad mesh cut along the face oval
                          (lap_model.mesh.face_mesh), textured with albedo.png
    albedo.png            the texture (from the photos by default, else a_t), 8-bit sRGB-as-is
    normal.png            normals of the smooth high-resolution surface, tangent space of the frontal
                          plane, OpenGL convention (+Y up)
    depth.png             d_t, 16-bit; params.json["depth_png"] gives the mapping back to model units
    depth_view.npy        float32 (R, R): depth in the photo's own view, NaN where there is no face
    depth_canonical.npy   float32 (64, 64): the ID-consistent canonical depth d_c of the collection
    params.json           light, view, aggregation weight, crop box, resolution, model id and version

Nothing is ever overwritten unless asked: :func:`existing_outputs` lets a caller refuse up front.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from .camera import FRAMING_OVAL_WIDTH
from .errors import LapError
from .mesh import depth_to_mesh, face_mesh, to_asset_frame, write_obj
from .results import Reconstruction

ASSET_FILES = (
    "mesh.obj",
    "mesh.mtl",
    "albedo.png",
    "normal.png",
    "depth.png",
    "depth_view.npy",
    "depth_canonical.npy",
    "params.json",
)
NORMAL_MAP_CONVENTION = (
    "tangent space of the frontal plane (the crop seen from the camera), OpenGL convention as Blender "
    "expects: R = +X image right, G = +Y image up, B = out of the face; rgb = n * 0.5 + 0.5"
)


def asset_folder_names(photo_paths: Sequence[str]) -> list[str]:
    """One distinct folder name per photo: its stem, then ``<stem>-2``, ``<stem>-3`` for repeats."""
    names: list[str] = []
    for path in photo_paths:
        stem = Path(path).stem or "photo"
        name, count = stem, 1
        while name in names:  # also keeps "a-2.jpg" apart from the second "a.jpg"
            count += 1
            name = f"{stem}-{count}"
        names.append(name)
    return names


def existing_outputs(folder: str | Path) -> list[Path]:
    """The asset files that already exist in ``folder`` (what writing there would overwrite)."""
    folder = Path(folder)
    return [folder / name for name in ASSET_FILES if (folder / name).exists()]


def encode_normal_map(normal: np.ndarray) -> np.ndarray:
    """(R, R, 3) camera-space unit normals -> (R, R, 3) uint8 tangent-space normal map (OpenGL, +Y up).

    Camera space is x right, y down, z away, and a face's normals point at the camera (-z); in the
    frontal plane's tangent frame T = +x, B = image up = -y, N = towards the camera = -z.
    """
    tangent_space = np.stack([normal[..., 0], -normal[..., 1], -normal[..., 2]], axis=-1)
    return np.round(np.clip(tangent_space * 0.5 + 0.5, 0, 1) * 255).astype(np.uint8)


def encode_depth_png(depth: np.ndarray) -> tuple[np.ndarray, float, float]:
    """(R, R) depth -> uint16 image and its (min, max): depth = min + (max - min) * value / 65535."""
    low, high = float(np.nanmin(depth)), float(np.nanmax(depth))
    span = high - low if high > low else 1.0
    return np.round((depth - low) / span * 65535).astype(np.uint16), low, high


def _write_png(path: Path, image: np.ndarray) -> None:
    pixels = image[..., ::-1] if image.ndim == 3 else image  # OpenCV writes BGR
    if not cv2.imwrite(str(path), np.ascontiguousarray(pixels)):
        raise LapError(f"{path}: could not write the image (is the folder writable?)")


def _rgb8(image: np.ndarray) -> np.ndarray:
    return np.round(np.clip(image, 0, 1) * 255).astype(np.uint8)


def asset_params(rec: Reconstruction, depth_range: tuple[float, float], face_width: float) -> dict:
    """Everything params.json says about one reconstruction."""
    crop = rec.crops[rec.target_index]
    x0, y0, x1, y1 = crop.box
    return {
        "photo": crop.path,
        "collection": [c.path for c in rec.crops],
        "target_index": rec.target_index,
        "resolution": rec.resolution,
        "model_id": rec.model_id,
        "model_version": rec.model_version,
        "aggregation_weight": float(rec.photo_weights[rec.target_index]),
        "aggregation_weights": [float(w) for w in rec.photo_weights],
        "crop_box": {"x0": x0, "y0": y0, "x1": x1, "y1": y1},
        "crop_detected": crop.detected,
        "original_size": {"width": crop.original_size[0], "height": crop.original_size[1]},
        "crop_to_original": np.asarray(crop.crop_to_original).tolist(),
        "light": {
            "ambient": rec.light.ambient,
            "diffuse": rec.light.diffuse,
            "direction": list(rec.light.direction),
            "direction_convention": "camera space (x right, y down, z away); from the surface to the light",
        },
        "view": {
            "rotation_deg": list(rec.view.rotation_deg),
            "translation": list(rec.view.translation),
            "convention": "Euler x (pitch), y (yaw), z (roll) applied X then Y then Z about "
            "(0, 0, rot_center_depth), then the translation, in model units",
        },
        "camera": {"fov_deg": rec.fov_deg, "rot_center_depth": rec.rot_center_depth},
        "depth_png": {
            "min": depth_range[0],
            "max": depth_range[1],
            "decode": "depth = min + (max - min) * value / 65535, in model units (face ~1 unit away)",
        },
        "mesh": {
            "face_width": face_width,
            "scale_rule": f"face_width / ({FRAMING_OVAL_WIDTH} * 2 * median_depth * tan(fov / 2))",
            "frame": "+Y up, the face looking along +Z, origin on the optical axis at the rotation centre "
                     "(rot_center_depth x scale), as in the Blender scene and its exports",
        },
        "normal_map": NORMAL_MAP_CONVENTION,
        "warnings": list(rec.warnings),
    }


def asset_mesh(rec: Reconstruction, face_width: float = 0.2, density: int | None = None, closed=False):
    """The mesh of ``rec`` in the asset frame: the artist-ready oval-cut mesh when the face prior is known."""
    if rec.face_mask is None:
        mesh = depth_to_mesh(rec.depth, rec.fov_deg, face_width=face_width)
    else:
        mesh = face_mesh(rec.depth, rec.fov_deg, rec.face_mask, density, closed, face_width)
    return to_asset_frame(mesh, asset_pivot(rec, mesh.scale))


def asset_pivot(rec: Reconstruction, scale: float) -> float:
    """The asset frame's origin depth in mesh units: the canonical rotation centre, which is the
    Blender scene's world origin (lap_blender_addon.geometry), so every export of one face coincides."""
    return float(rec.rot_center_depth) * float(scale)


def _baked_normals(rec: Reconstruction) -> np.ndarray:
    """Normals baked from the high-resolution surface the texture lies on (else the model's at R)."""
    return rec.texture_normal if rec.texture_normal is not None else rec.normal


def write_asset(
    rec: Reconstruction, folder: str | Path, overwrite: bool = False, face_width: float = 0.2
) -> dict[str, Path]:
    """Write the asset files of ``rec`` into ``folder`` (created if needed); returns name -> path.

    Refuses (LapError naming the first file) when any asset file exists there, unless ``overwrite``.
    """
    folder = Path(folder)
    clashes = existing_outputs(folder)
    if clashes and not overwrite:
        more = f" and {len(clashes) - 1} more" if len(clashes) > 1 else ""
        raise LapError(f"{clashes[0]}: already exists{more} (use --overwrite to replace)")
    if folder.exists() and not folder.is_dir():
        raise LapError(f"{folder}: is a file, not a folder for the asset")
    folder.mkdir(parents=True, exist_ok=True)
    paths = {name: folder / name for name in ASSET_FILES}

    write_obj(paths["mesh.obj"], asset_mesh(rec, face_width), "mesh.mtl", "albedo.png", overwrite=True)
    _write_png(paths["albedo.png"], _rgb8(rec.texture if rec.texture is not None else rec.albedo))
    _write_png(paths["normal.png"], encode_normal_map(_baked_normals(rec)))
    depth16, low, high = encode_depth_png(rec.depth)
    _write_png(paths["depth.png"], depth16)
    np.save(paths["depth_view.npy"], rec.depth_view.astype(np.float32))
    np.save(paths["depth_canonical.npy"], rec.canonical_depth.astype(np.float32))
    params = asset_params(rec, (low, high), face_width)
    paths["params.json"].write_text(json.dumps(params, indent=2) + "\n")
    return paths
