"""The face mesh (attribute API, UV map, smooth shading) and its object."""

from __future__ import annotations

import bpy
import numpy as np

from .. import keys


def face_mesh(name: str, arrays, vertices: np.ndarray, created: list) -> bpy.types.Mesh:
    """A quad mesh of ``vertices`` (already in the world frame) with the quads, UVs and feather of the
    ``lap_model.results.MeshArrays`` ``arrays``."""
    quads, uvs = np.asarray(arrays.quads), np.asarray(arrays.uvs)
    me = bpy.data.meshes.new(name)
    created.append(me)
    n_faces = len(quads)
    me.vertices.add(len(vertices))
    me.loops.add(n_faces * 4)
    me.polygons.add(n_faces)
    me.attributes["position"].data.foreach_set("vector", vertices.astype(np.float32).ravel())
    me.attributes[".corner_vert"].data.foreach_set("value", quads.astype(np.int32).ravel())
    me.polygons.foreach_set("loop_start", np.arange(0, n_faces * 4, 4, dtype=np.int32))
    me.uv_layers.new(name=keys.UV_MAP)  # a 2D corner attribute: set through the attribute API, a plain copy
    me.attributes[keys.UV_MAP].data.foreach_set("vector", uvs[quads.ravel()].astype(np.float32).ravel())
    me.update(calc_edges=True)
    me.shade_smooth()
    if getattr(arrays, "feather", None) is not None:  # 1 inside the face, 0 on the oval rim (for masking)
        feather = me.attributes.new(keys.FEATHER, "FLOAT", "POINT")
        feather.data.foreach_set("value", np.asarray(arrays.feather, dtype=np.float32))
    return me


def face_object(name: str, me: bpy.types.Mesh, material: bpy.types.Material, created: list):
    """The face object holding ``me`` with ``material``."""
    me.materials.append(material)
    face = bpy.data.objects.new(name, me)
    created.append(face)
    return face
