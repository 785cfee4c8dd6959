"""Rebuild the head's low level of detail (``lap_model/head/assets/ict_head_low.npz``) from the template.

    python scripts/build_head_lod.py

Blender's Decimate modifier in Un-Subdivide mode dissolves every other edge loop of the template's
quad grid, each time it runs: twice on the skin and the mouth, once on the eyeballs (whose pupil,
round a pole of the sphere, would keep 5 polygons of its 109 after two).  It removes vertices and
never moves one, so the low level is a fixed sub-mesh of the template: each of its vertices is a
template vertex, each corner keeps that vertex's UV, and any person's low head is the full head
indexed by ``vertices``.  It runs once, here; the runtime only reads the file (no bpy).

The file holds ``vertices`` (V_low,) the template vertex of each low vertex (ascending), and the low
polygons as ``face_sizes`` (F_low,), ``corner_verts`` (C_low,) into the low vertices, ``corner_uvs``
(C_low, 2) and ``face_part`` (F_low,) into the template's part names.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

import numpy as np

from lap_model.head.template import EYE_PARTS, MOUTH_PARTS, SKIN_PARTS, load_template

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="lap_lod_"))

OUT = Path(__file__).resolve().parents[1] / "lap_model" / "head" / "assets" / "ict_head_low.npz"
# un-subdivide iterations of each group of parts (the groups share no vertex)
GROUPS = {"skin": (SKIN_PARTS, 2), "eyes": (EYE_PARTS, 1), "mouth": (MOUTH_PARTS, 2)}


def template_bmesh(template, parts):
    """The template's polygons of ``parts`` as a BMesh with their vertex index, polygon part and corner
    UVs as layers."""
    import bmesh

    bm = bmesh.new()
    # layers before elements: adding a layer invalidates the Python handles of existing elements
    index, part, uv = (bm.verts.layers.int.new("index"), bm.faces.layers.int.new("part"),
                       bm.loops.layers.uv.new("uv"))  # fmt: skip
    codes = [template.part_names.index(n) for n in parts]
    verts = {}
    in_parts = np.repeat(np.isin(template.face_part, codes), template.face_sizes)
    for i in np.unique(template.corner_verts[in_parts]):
        verts[i] = bm.verts.new(template.neutral[i])
        verts[i][index] = int(i)
    corner = 0
    for polygon, code in zip(template.polygons(), template.face_part, strict=True):
        if code not in codes:
            corner += len(polygon)
            continue
        face = bm.faces.new([verts[i] for i in polygon])
        face[part] = int(code)
        for loop in face.loops:
            loop[uv].uv = template.corner_uvs[corner]
            corner += 1
    return bm


def unsubdivided(template, parts, iterations: int):
    """(template vertex per low vertex, face sizes, corner vertices (template indices), corner UVs, parts);
    refuses a result where a vertex moved."""
    import bpy

    mesh = bpy.data.meshes.new("lap_lod")
    template_bmesh(template, parts).to_mesh(mesh)
    obj = bpy.data.objects.new("lap_lod", mesh)
    bpy.context.scene.collection.objects.link(obj)
    mod = obj.modifiers.new("lod", "DECIMATE")
    mod.decimate_type, mod.iterations = "UNSUBDIV", iterations
    low = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).to_mesh()
    index = np.array([a.value for a in low.attributes["index"].data], np.int64)
    sizes = np.array([len(p.vertices) for p in low.polygons], np.int64)
    corners = index[np.array([v for p in low.polygons for v in p.vertices], np.int64)]
    uvs = np.array([d.uv[:] for d in low.uv_layers["uv"].data], np.float32)
    parts = np.array([a.value for a in low.attributes["part"].data], np.int64)
    moved = np.abs(np.array([v.co[:] for v in low.vertices]) - template.neutral[index]).max()
    if moved > 1e-5:  # centimetres (the template is float32)
        raise SystemExit(f"un-subdivide moved a vertex by {moved:.3g} cm")
    return index, sizes, corners, uvs, parts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    template = load_template()
    groups = [unsubdivided(template, parts, iterations) for parts, iterations in GROUPS.values()]
    sizes, corners, uvs, parts = (np.concatenate([g[k] for g in groups]) for k in range(1, 5))
    kept = np.unique(corners)  # ascending template order, so the low head reads like the full one
    low_of = np.full(template.num_vertices, -1, np.int64)
    low_of[kept] = np.arange(len(kept))
    np.savez_compressed(args.out, vertices=kept.astype(np.int32), face_sizes=sizes.astype(np.uint8),
                        corner_verts=low_of[corners].astype(np.int32), corner_uvs=uvs,
                        face_part=parts.astype(np.uint8))  # fmt: skip
    print(f"{args.out}: {len(kept)} vertices, {len(sizes)} polygons ({(sizes == 4).mean():.0%} quads)")


if __name__ == "__main__":
    main()
