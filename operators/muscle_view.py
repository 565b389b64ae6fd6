"""Muscles made visible: a geometry-nodes modifier draws every edge whose ``creeper_muscle`` is
true as a thin red tube (material "Creeper Muscle"), in object and edit mode alike.

Because the tubes are real evaluated geometry, a script can check what the user sees without
rendering: the evaluated mesh of a creature has faces with that material exactly along its muscles.
The modifier is off for renders; the drawn mesh itself is untouched.
"""

import bpy

from .mesh_model import MUSCLE, MUSCLE_VIEW as MODIFIER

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
    group = bpy.data.node_groups.new(NODE_GROUP, "GeometryNodeTree")
    group.interface.new_socket("Geometry", in_out='INPUT', socket_type='NodeSocketGeometry')
    group.interface.new_socket("Geometry", in_out='OUTPUT', socket_type='NodeSocketGeometry')

    nodes, links = group.nodes, group.links
    group_in = nodes.new("NodeGroupInput")
    group_out = nodes.new("NodeGroupOutput")
    muscle = nodes.new("GeometryNodeInputNamedAttribute")
    muscle.data_type = 'BOOLEAN'
    muscle.inputs["Name"].default_value = MUSCLE
    to_curve = nodes.new("GeometryNodeMeshToCurve")
    # The tubes' radius follows the creature's size: a fraction of its bounding box diagonal.
    bounds = nodes.new("GeometryNodeBoundBox")
    diagonal = nodes.new("ShaderNodeVectorMath")
    diagonal.operation = 'DISTANCE'
    radius = nodes.new("ShaderNodeMath")
    radius.operation = 'MULTIPLY'
    radius.inputs[1].default_value = RADIUS_FRACTION
    profile = nodes.new("GeometryNodeCurvePrimitiveCircle")
    profile.inputs["Resolution"].default_value = 6
    to_mesh = nodes.new("GeometryNodeCurveToMesh")
    set_material = nodes.new("GeometryNodeSetMaterial")
    set_material.inputs["Material"].default_value = _material()
    join = nodes.new("GeometryNodeJoinGeometry")

    links.new(group_in.outputs["Geometry"], to_curve.inputs["Mesh"])
    links.new(muscle.outputs["Attribute"], to_curve.inputs["Selection"])
    links.new(group_in.outputs["Geometry"], bounds.inputs["Geometry"])
    links.new(bounds.outputs["Min"], diagonal.inputs[0])
    links.new(bounds.outputs["Max"], diagonal.inputs[1])
    links.new(diagonal.outputs["Value"], radius.inputs[0])
    links.new(radius.outputs["Value"], profile.inputs["Radius"])
    links.new(to_curve.outputs["Curve"], to_mesh.inputs["Curve"])
    links.new(profile.outputs["Curve"], to_mesh.inputs["Profile Curve"])
    links.new(to_mesh.outputs["Mesh"], set_material.inputs["Geometry"])
    links.new(group_in.outputs["Geometry"], join.inputs["Geometry"])
    links.new(set_material.outputs["Geometry"], join.inputs["Geometry"])
    links.new(join.outputs["Geometry"], group_out.inputs["Geometry"])
    for x, node in enumerate((group_in, muscle, to_curve, to_mesh, set_material, join, group_out)):
        node.location = (x * 200, 0)
    for x, node in enumerate((bounds, diagonal, radius, profile)):
        node.location = (x * 200, -250)
    return group
