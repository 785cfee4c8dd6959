"""The face material: Principled BSDF with the albedo texture and an optional tangent-space normal map."""

from __future__ import annotations

import bpy

from .. import keys

SKIN_ROUGHNESS = 0.6
SKIN_SPECULAR = 0.25  # skin is a weak reflector; the albedo is diffuse


def face_material(
    name: str, albedo: bpy.types.Image, normal: bpy.types.Image | None, created: list
) -> bpy.types.Material:
    """``albedo`` (and ``normal``, when given) wired into a Principled BSDF."""
    mat = bpy.data.materials.new(name)
    created.append(mat)
    if mat.node_tree is None:  # Blender < 5.0 creates materials without nodes
        mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    nodes.clear()
    out = nodes.new("ShaderNodeOutputMaterial")
    out.location = (400, 0)
    bsdf = nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.location = (100, 0)
    bsdf.inputs["Roughness"].default_value = SKIN_ROUGHNESS
    bsdf.inputs["Specular IOR Level"].default_value = SKIN_SPECULAR
    tex = _image_node(nodes, keys.NODE_ALBEDO, albedo, (-300, 100))
    links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    if normal is not None:
        _normal_map(nodes, links, normal, bsdf)
    links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    return mat


def _image_node(nodes, name: str, image: bpy.types.Image, location):
    node = nodes.new("ShaderNodeTexImage")
    node.name = node.label = name
    node.image = image
    node.location = location
    return node


def _normal_map(nodes, links, normal: bpy.types.Image, bsdf) -> None:
    ntex = _image_node(nodes, keys.NODE_NORMAL, normal, (-300, -250))
    nmap = nodes.new("ShaderNodeNormalMap")
    nmap.space = "TANGENT"
    nmap.uv_map = keys.UV_MAP
    nmap.location = (-50, -250)
    links.new(ntex.outputs["Color"], nmap.inputs["Color"])
    links.new(nmap.outputs["Normal"], bsdf.inputs["Normal"])
