"""The world: a uniform white background of strength ``ambient`` gives the model's ambient term."""

from __future__ import annotations

import bpy


def ambient_world(name: str, ambient: float, created: list) -> bpy.types.World:
    world = bpy.data.worlds.new(name)
    created.append(world)
    if world.node_tree is None:
        world.use_nodes = True
    nodes = world.node_tree.nodes
    bg = next((n for n in nodes if n.type == "BACKGROUND"), None)
    if bg is None:
        nodes.clear()
        out = nodes.new("ShaderNodeOutputWorld")
        bg = nodes.new("ShaderNodeBackground")
        world.node_tree.links.new(bg.outputs["Background"], out.inputs["Surface"])
    bg.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    bg.inputs["Strength"].default_value = float(ambient)
    world.color = (float(ambient),) * 3
    return world
