"""The full head (``lap_model.head.build.HeadArrays``): mesh, ARKit shape keys, skin and eye materials.

One object on the template's fixed topology: polygons (quads and a few triangles) with the atlas UVs,
material slots skin / sclera / iris / pupil / teeth / gums (``HeadArrays.material_slot``), a Basis
shape key and the 51 ARKit keys, set to the photo's expression (or all 0 for the neutral head).
"""

from __future__ import annotations

import bpy
import numpy as np

from lap_model.head.template import EYE_MATERIALS

from .. import keys
from .images import srgb_to_linear
from .material import face_material

EXPRESSIONS = ("PHOTO", "NEUTRAL")


def head_mesh(name: str, head, vertices: np.ndarray, created: list) -> bpy.types.Mesh:
    """The polygons of ``head`` on ``vertices`` (already in the world frame), UVs and material indices."""
    sizes = np.asarray(head.face_sizes, np.int32)
    corners = np.asarray(head.corner_verts, np.int32)
    me = bpy.data.meshes.new(name)
    created.append(me)
    me.vertices.add(len(vertices))
    me.loops.add(len(corners))
    me.polygons.add(len(sizes))
    me.attributes["position"].data.foreach_set("vector", vertices.astype(np.float32).ravel())
    me.attributes[".corner_vert"].data.foreach_set("value", corners)
    me.polygons.foreach_set("loop_start", np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int32))
    uv = me.uv_layers.new(name=keys.UV_MAP)
    uv.data.foreach_set("uv", np.asarray(head.corner_uvs, np.float32).ravel())
    me.polygons.foreach_set("material_index", np.asarray(head.material_slot, np.int32))
    me.update(calc_edges=True)
    me.validate()
    me.shade_smooth()
    return me


def add_shape_keys(obj: bpy.types.Object, head, deltas_world: np.ndarray, expression: str) -> None:
    """Basis and one key per ARKit name; values at the photo's weights (or 0 for "NEUTRAL")."""
    basis = obj.shape_key_add(name="Basis", from_mix=False)
    base = np.empty(len(basis.data) * 3, np.float32)
    basis.data.foreach_get("co", base)
    weights = np.asarray(head.expression_weights, np.float32)
    for name, delta, weight in zip(head.shape_key_names, deltas_world, weights, strict=True):
        key = obj.shape_key_add(name=name, from_mix=False)
        key.data.foreach_set("co", base + delta.astype(np.float32).ravel())
        key.slider_min, key.slider_max = 0.0, 1.0
        key.value = float(weight) if expression == "PHOTO" else 0.0


def eye_material(name: str, colour, created: list, image: bpy.types.Image | None = None):
    """A Principled BSDF of ``colour`` (display values) or, given one, of the ``image`` (the eye
    texture, ``colour`` then the viewport's), glossy like a wet eye."""
    mat = bpy.data.materials.new(name)
    created.append(mat)
    if mat.node_tree is None:
        mat.use_nodes = True
    bsdf = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    linear = [float(c) for c in srgb_to_linear(colour)]
    bsdf.inputs["Base Color"].default_value = (*linear, 1.0)
    if image is not None:
        tex = mat.node_tree.nodes.new("ShaderNodeTexImage")
        tex.name = tex.label = keys.NODE_EYES
        tex.image, tex.location = image, (-300, 100)
        mat.node_tree.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    bsdf.inputs["Roughness"].default_value = 0.15
    mat.diffuse_color = (*linear, 1.0)
    return mat


def head_object(name: str, head, vertices: np.ndarray, deltas_world: np.ndarray, albedo, expression: str,
                created: list, eyes=None) -> bpy.types.Object:  # fmt: skip
    """The head object: mesh, skin material with the baked ``albedo``, the sclera, iris and pupil on the
    ``eyes`` image (when there is one), the other materials plain, shape keys."""
    me = head_mesh(f"{name} mesh", head, vertices, created)
    for material in head.materials:  # the slots of head.material_slot, in order
        if material == "skin":
            me.materials.append(face_material(f"{name} skin", albedo, None, created))
        else:
            # head.colours are display (sRGB) values, from the photo where it shows the part
            image = eyes if material in EYE_MATERIALS else None
            me.materials.append(eye_material(f"{name} {material}", head.colours[material], created, image))
    obj = bpy.data.objects.new(name, me)
    created.append(obj)
    add_shape_keys(obj, head, deltas_world, expression)
    obj[keys.HEAD_EXPRESSION] = expression
    return obj
