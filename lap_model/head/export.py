"""The full head as files: the neutral head as OBJ (+ MTL, the baked atlas) and its shape keys.

``head.obj`` is the neutral head in the OBJ / glTF convention of :func:`lap_model.mesh.to_asset_frame`
(+Y up, the face looking along +Z, origin on the optical axis at the rotation centre), polygons as the
template has them (quads and a few triangles), one UV per corner, materials ``skin``, ``sclera``,
``iris``, ``pupil`` (all three on ``head_eyes.png``), ``teeth``, ``gums``. ``head_shape_keys.npz``
holds ``names`` (51 ARKit names), ``deltas`` (51, V, 3) float32 in the same frame, and ``weights``
(51,) the photo's expression.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..errors import LapError
from .template import EYE_MATERIALS

HEAD_FILES = ("head.obj", "head.mtl", "head_albedo.png", "head_eyes.png", "head_shape_keys.npz")


def existing_head_outputs(folder: str | Path) -> list[Path]:
    return [Path(folder) / name for name in HEAD_FILES if (Path(folder) / name).exists()]


def face_vertices(head) -> np.ndarray:
    """The indices of the vertices of the head's face part (at either level of detail)."""
    face = np.repeat(head.face_part == head.part_names.index("face"), head.face_sizes)
    return np.unique(head.corner_verts[face])


def asset_frame(head, pivot: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3), deltas (K, V, 3)) turned 180 degrees about X about the depth ``pivot`` (the
    face relief's, :func:`lap_model.export.asset_pivot`, so both assets overlay; None: the head's face's
    median depth)."""
    v = head.vertices.astype(np.float64)
    pivot = float(np.median(v[face_vertices(head), 2])) if pivot is None else float(pivot)
    turn = np.array([1.0, -1.0, -1.0])
    deltas = (head.shape_key_deltas * turn).astype(np.float32)
    return (v * turn + [0.0, 0.0, pivot]).astype(np.float32), deltas


def obj_text(head, vertices: np.ndarray, mtl_name: str) -> str:
    """The OBJ of the head: one ``vt`` per corner, faces grouped by material slot."""
    lines = [f"mtllib {mtl_name}", "o head"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    lines += [f"vt {u:.6f} {v:.6f}" for u, v in head.corner_uvs]
    starts = np.concatenate([[0], np.cumsum(head.face_sizes)[:-1]])
    for slot, material in enumerate(head.materials):
        lines.append(f"usemtl {material}")
        mine = head.material_slot == slot
        for start, size in zip(starts[mine], head.face_sizes[mine], strict=True):
            corners = range(start, start + size)
            lines.append("f " + " ".join(f"{head.corner_verts[c] + 1}/{c + 1}" for c in corners))
    return "\n".join(lines) + "\n"


def mtl_text(head, texture_name: str, eye_texture_name: str) -> str:
    colours = head.colours
    out = []
    for material in head.materials:
        out += [f"newmtl {material}", "Ka 0 0 0", "Ks 0.1 0.1 0.1", "illum 2"]
        if material == "skin":
            out += ["Kd 1 1 1", f"map_Kd {texture_name}"]
        elif material in EYE_MATERIALS:
            out += ["Kd 1 1 1", f"map_Kd {eye_texture_name}"]
        else:
            out.append("Kd {:.4f} {:.4f} {:.4f}".format(*colours[material]))
    return "\n".join(out) + "\n"


def _write_png(path: Path, image: np.ndarray | None, fill) -> None:
    """``image`` (H, W, 3) in [0, 1] as an 8-bit PNG (None: a small plain ``fill``)."""
    image = image if image is not None else np.full((8, 16, 3), fill, np.float32)
    rgb8 = (np.clip(image, 0.0, 1.0) * 255).round().astype(np.uint8)
    if not cv2.imwrite(str(path), rgb8[..., ::-1]):
        raise LapError(f"{path}: could not be written")


def write_head(head, folder: str | Path, overwrite: bool = False,
               pivot: float | None = None) -> dict[str, Path]:  # fmt: skip
    """Write :data:`HEAD_FILES` of ``head`` (``lap_model.head.build.HeadArrays``) into ``folder``;
    ``pivot``: see :func:`asset_frame`."""
    folder = Path(folder)
    clashes = existing_head_outputs(folder)
    if clashes and not overwrite:
        raise LapError(f"{clashes[0]}: already exists (use --overwrite to replace)")
    folder.mkdir(parents=True, exist_ok=True)
    paths = {name: folder / name for name in HEAD_FILES}
    vertices, deltas = asset_frame(head, pivot)
    paths["head.obj"].write_text(obj_text(head, vertices, "head.mtl"))
    paths["head.mtl"].write_text(mtl_text(head, "head_albedo.png", "head_eyes.png"))
    _write_png(paths["head_albedo.png"], head.texture, 0.6)
    _write_png(paths["head_eyes.png"], head.eye_texture, head.colours["sclera"])
    np.savez_compressed(paths["head_shape_keys.npz"], names=np.array(head.shape_key_names), deltas=deltas,
                        weights=head.expression_weights.astype(np.float32))  # fmt: skip
    return paths
