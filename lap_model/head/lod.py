"""The head's levels of detail: "full" (the template, 24,591 vertices) and "low" (8,502).

The low level is a fixed sub-mesh of the template, chosen once (``scripts/build_head_lod.py``,
``assets/ict_head_low.npz``): its vertices are template vertices and its corners keep their UVs, so
every person's low head has the same vertices, polygons and UVs, its shape keys are the full head's
at those vertices, and it uses the same baked atlas.

    low = at_detail(head, "low")    # HeadArrays -> HeadArrays
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cache
from pathlib import Path

import numpy as np

from .template import load_template, material_slots

DETAILS = ("full", "low")
LOW_ASSET = Path(__file__).resolve().parent / "assets" / "ict_head_low.npz"


@dataclass(frozen=True)
class SubMesh:
    """A level of detail as template vertices and its own polygons."""

    vertices: np.ndarray  # (V_low,) int64, the template vertex of each low vertex (ascending)
    face_sizes: np.ndarray  # (F_low,) int32, 3 or 4
    corner_verts: np.ndarray  # (C_low,) int32 into ``vertices``
    corner_uvs: np.ndarray  # (C_low, 2) float32, the full head's UV of each corner's vertex
    face_part: np.ndarray  # (F_low,) int32 into the template's part names
    material_slot: np.ndarray  # (F_low,) int32 into lap_model.head.template.MATERIALS


@cache
def low_mesh() -> SubMesh:
    """The vendored low level (read once)."""
    template = load_template()
    with np.load(LOW_ASSET) as d:
        vertices = d["vertices"].astype(np.int64)
        sizes, corners = d["face_sizes"].astype(np.int32), d["corner_verts"].astype(np.int32)
        parts = d["face_part"].astype(np.int32)
        uvs = d["corner_uvs"].astype(np.float32)
    slots = material_slots(template.neutral[vertices], sizes, corners, parts, template.part_names)
    uvs = template.atlas_uvs(vertices[corners], uvs, np.repeat(parts, sizes))  # the full head's eye UVs
    return SubMesh(vertices, sizes, corners, uvs, parts, slots.astype(np.int32))


def at_detail(head, detail: str):
    """``head`` (:class:`lap_model.head.build.HeadArrays`, full detail) at ``detail`` ("full" or "low")."""
    from ..errors import ConfigError

    if detail not in DETAILS:
        raise ConfigError(f"unknown head detail {detail!r}; choose one of {', '.join(DETAILS)}")
    if detail == head.detail:
        return head
    if head.detail != "full":
        raise ConfigError(f"a {head.detail!r} head has no {detail!r} level; build it at full detail")
    low = low_mesh()
    return replace(
        head, vertices=head.vertices[low.vertices], face_sizes=low.face_sizes, corner_verts=low.corner_verts,
        corner_uvs=low.corner_uvs, face_part=low.face_part, material_slot=low.material_slot,
        shape_key_deltas=np.ascontiguousarray(head.shape_key_deltas[:, low.vertices]), detail=detail,
    )  # fmt: skip
