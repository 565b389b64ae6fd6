"""Muscles made visible: a geometry-nodes modifier draws every edge whose ``creeper_muscle`` is
true as a thin red tube (material "Creeper Muscle"), in object and edit mode alike.

Because the tubes are real evaluated geometry, a script can check what the user sees without
rendering: the evaluated mesh of a creature has faces with that material exactly along its muscles.
The modifier is off for renders; the drawn mesh itself is untouched.
"""

import bpy

from .mesh_model import MUSCLE_VIEW as MODIFIER
from .node_tubes import geometry_tree, muscle_flag, tubes_along_edges

NODE_GROUP = "Creeper Muscles"
MATERIAL = "Creeper Muscle"
RADIUS_FRACTION = 0.006
_RED = (0.85, 0.08, 0.05, 1.0)


def ensure_muscle_view(obj) -> bpy.types.Modifier:
    """Give `obj` the muscle modifier (once)."""
    modifier = obj.modifiers.get(MODIFIER)
    if modifier is None or modifier.type != 'NODES':
        modifier = obj.modifiers.new(MODIFIER, 'NODES')
        modifier.show_in_editmode = True
        modifier.show_render = False
    modifier.node_group = _node_group()
    return modifier


def _material() -> bpy.types.Material:
    material = bpy.data.materials.get(MATERIAL)
    if material is None:
        material = bpy.data.materials.new(MATERIAL)
        material.diffuse_color = _RED
    return material


def _node_group() -> bpy.types.NodeTree:
    """The shared node group: mesh + tubes along the muscle edges."""
    group = bpy.data.node_groups.get(NODE_GROUP)
    if group is not None and group.bl_idname == "GeometryNodeTree":
        return group
    group, group_in, group_out = geometry_tree(NODE_GROUP)
    nodes, links = group.nodes, group.links
    muscle = muscle_flag(group)
    # The tubes' radius follows the creature's size: a fraction of its bounding box diagonal.
    bounds = nodes.new("GeometryNodeBoundBox")
    diagonal = nodes.new("ShaderNodeVectorMath")
    diagonal.operation = 'DISTANCE'
    radius = nodes.new("ShaderNodeMath")
    radius.operation = 'MULTIPLY'
    radius.inputs[1].default_value = RADIUS_FRACTION
    profile = nodes.new("GeometryNodeCurvePrimitiveCircle")
    profile.inputs["Resolution"].default_value = 6
    join = nodes.new("GeometryNodeJoinGeometry")

    links.new(group_in.outputs["Geometry"], bounds.inputs["Geometry"])
    links.new(bounds.outputs["Min"], diagonal.inputs[0])
    links.new(bounds.outputs["Max"], diagonal.inputs[1])
    links.new(diagonal.outputs["Value"], radius.inputs[0])
    links.new(radius.outputs["Value"], profile.inputs["Radius"])
    tubes = tubes_along_edges(group, group_in.outputs["Geometry"], muscle.outputs["Attribute"],
                              profile.outputs["Curve"], _material(), location=(400, 0))
    links.new(group_in.outputs["Geometry"], join.inputs["Geometry"])
    links.new(tubes, join.inputs["Geometry"])
    links.new(join.outputs["Geometry"], group_out.inputs["Geometry"])
    for x, node in ((0, group_in), (200, muscle), (1000, join), (1200, group_out)):
        node.location = (x, 0)
    for x, node in enumerate((bounds, diagonal, radius, profile)):
        node.location = (x * 200, -250)
    return group
