"""Rebuild the compact head template (``lap_model/head/assets/ict_head.npz``) from ICT-FaceKit.

    git clone https://github.com/ICT-VGL/ICT-FaceKit
    python scripts/build_head_template.py ICT-FaceKit/FaceXModel

What it keeps of ICT-FaceKit's Face Model Light (MIT licence, USC ICT; see
``lap_model/head/assets/LICENSE-ICT-FaceKit``):

* the skin (face, head and neck, mouth socket, both eye sockets: upstream vertices 0-14061, polygons
  0-14033), the gums and tongue (14062-17038), the teeth (17039-21450) and both eyeballs (sclera and
  iris, 21451-24590): upstream vertices 0-24590 in their own order (the lacrimal fluid, eye blend and
  occlusion meshes and the eyelashes are left out);
* its polygons (quads and a few triangles) as ``face_sizes`` + ``corner_verts``, per-corner UVs
  packed into one atlas (the face tile to u in [0, 0.5], the back-of-head tile to [0.5, 1]; the
  eyeballs keep their own unit tile and material);
* the neutral (float32, centimetres, y up, the face looking along +z), the 100 identity modes and the
  53 expression shapes as float16 deltas from the neutral;
* the correspondence of MediaPipe's 468 canonical landmarks to the skin (a triangle and barycentric
  weights each), made by aligning the neutral to MediaPipe's canonical mesh (a similarity on nine
  obvious points, then three rounds of an identity fit and closest points on the face surface).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from lap_model.head.correspondence import closest_points, fit_modes, similarity

ROOT = Path(__file__).resolve().parents[1]

OUT = ROOT / "lap_model" / "head" / "assets" / "ict_head.npz"
CANONICAL = ROOT / "lap_model" / "data" / "assets" / "canonical_face_mesh.npz"
KEPT_VERTICES = 24591  # upstream vertices 0-24590: skin, gums and tongue, teeth, eyeballs
# polygon ranges of the parts kept (upstream README), in the order of PART_NAMES
PART_POLYGONS = [(0, 9230), (9230, 11144), (11144, 13226), (13226, 13630), (13630, 14034),
                 (21496, 22296), (22296, 23094), (23094, 23894), (23894, 24692),
                 (14034, 17006), (17006, 21496)]  # fmt: skip
PART_NAMES = ["face", "head_neck", "mouth_socket", "eye_socket_l", "eye_socket_r",
              "sclera_l", "iris_l", "sclera_r", "iris_r", "gums_tongue", "teeth"]  # fmt: skip
FACE_VERTICES = 9409
# Multi-PIE 68 index -> MediaPipe index: chin, nose bridge, nose tip, eye corners, mouth corners
ANCHORS_68 = [8, 27, 30, 36, 39, 42, 45, 48, 54]
ANCHORS_MP = [152, 168, 4, 33, 133, 362, 263, 61, 291]


def read_vertices(path: Path) -> np.ndarray:
    lines = [line for line in path.read_text().splitlines() if line.startswith("v ")]
    return np.array([line.split()[1:4] for line in lines], np.float64)


def read_polygons(path: Path):
    """(uvs (T, 2), polygons: list of [(vertex, uv), ...]) of an OBJ, 0-based."""
    uvs, polygons = [], []
    for line in path.read_text().splitlines():
        if line.startswith("vt "):
            uvs.append(line.split()[1:3])
        elif line.startswith("f "):
            polygons.append([tuple(int(x) - 1 for x in c.split("/")[:2]) for c in line.split()[1:]])
    return np.array(uvs, np.float64), polygons


def kept_vertices() -> np.ndarray:
    return np.arange(KEPT_VERTICES)


def topology(path: Path) -> dict:
    """Faces, per-corner atlas UVs and parts of the kept polygons, in the renumbered vertex order."""
    uvs, polygons = read_polygons(path)
    remap = np.full(KEPT_VERTICES, -1, np.int64)
    remap[kept_vertices()] = np.arange(len(kept_vertices()))
    sizes, verts, corner_uv, part = [], [], [], []
    for index, (lo, hi) in enumerate(PART_POLYGONS):
        for poly in polygons[lo:hi]:
            sizes.append(len(poly))
            verts += [remap[v] for v, _ in poly]
            corner_uv += [uvs[t] for _, t in poly]
            part.append(index)
    verts, corner_uv, part = np.array(verts), np.array(corner_uv), np.array(part, np.uint8)
    if (verts < 0).any():
        raise SystemExit("a kept polygon uses a vertex outside the kept parts")
    skin_corner = np.repeat(part < 5, sizes)
    corner_uv[skin_corner, 0] /= 2.0  # tiles [0, 1] (face) and [1, 2] (back of the head) -> [0, 1]
    return {"face_sizes": np.array(sizes, np.uint8), "corner_verts": verts.astype(np.int32),
            "corner_uvs": corner_uv.astype(np.float32), "face_part": part}  # fmt: skip


def deltas(folder: Path, names: list[str], neutral: np.ndarray) -> np.ndarray:
    keep = kept_vertices()
    out = np.empty((len(names), len(keep), 3), np.float16)
    for i, name in enumerate(names):
        out[i] = (read_vertices(folder / f"{name}.obj")[keep] - neutral).astype(np.float16)
    return out


def face_triangles(sizes: np.ndarray, corners: np.ndarray, part: np.ndarray) -> np.ndarray:
    """The face part's polygons fanned into triangles (for closest points)."""
    sizes = sizes.astype(np.int64)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    tris = []
    for start, size in zip(starts[part == 0], sizes[part == 0], strict=True):
        tris += [(corners[start], corners[start + k], corners[start + k + 1]) for k in range(1, size - 1)]
    return np.array(tris, np.int64)


def mediapipe_correspondence(neutral, identity, tris, landmarks68) -> tuple[np.ndarray, np.ndarray, float]:
    """MediaPipe's 468 canonical landmarks -> (triangles (468, 3), barycentric (468, 3), mean distance cm)."""
    target = np.load(CANONICAL)["vertices"].astype(np.float64)
    s, rot, t = similarity(neutral[landmarks68[ANCHORS_68]], target[ANCHORS_MP])
    target = (target - t) @ rot / s  # MediaPipe's mesh into the ICT frame
    shape = neutral
    for _ in range(3):
        tri, bary, _ = closest_points(shape, tris, target)
        coeffs = fit_modes(shape=neutral, modes=identity, tri=tri, bary=bary, target=target, reg=1.0)
        shape = neutral + np.tensordot(coeffs, identity, 1)
    tri, bary, dist = closest_points(shape, tris, target)
    return tri.astype(np.int32), bary.astype(np.float32), float(dist.mean())


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("upstream", type=Path, help="ICT-FaceKit's FaceXModel folder")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    folder = args.upstream
    config = json.loads((folder / "vertex_indices.json").read_text())
    neutral = read_vertices(folder / "generic_neutral_mesh.obj")[kept_vertices()]
    arrays = topology(folder / "generic_neutral_mesh.obj")
    expressions = list(config["expressions"])
    identity = deltas(folder, [f"identity{i:03d}" for i in range(100)], neutral)
    expression = deltas(folder, expressions, neutral)
    landmarks68 = np.array(config["idx_to_landmark_verts"], np.int32)
    tris = face_triangles(arrays["face_sizes"], arrays["corner_verts"], arrays["face_part"])
    tri, bary, dist = mediapipe_correspondence(neutral, identity.astype(np.float64), tris, landmarks68)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        args.out, neutral=neutral.astype(np.float32), identity=identity, expression=expression,
        expression_names=np.array(expressions), part_names=np.array(PART_NAMES),
        landmarks68=landmarks68, mediapipe_triangles=tri, mediapipe_barycentric=bary, **arrays,
    )  # fmt: skip
    print(f"{args.out}: {args.out.stat().st_size / 2**20:.1f} MiB; {len(neutral)} vertices, "
          f"{len(arrays['face_sizes'])} polygons, {len(identity)} identity modes, {len(expression)} "
          f"expressions; MediaPipe correspondence mean distance {dist:.3f} cm")  # fmt: skip


if __name__ == "__main__":
    main()
