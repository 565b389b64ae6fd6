"""Geometry-node pieces shared by the muscle view and the bake's render body: a tree with one
geometry in and out, the muscle flag of each edge, and tubes along chosen edges."""

import bpy

from .mesh_model import MUSCLE


def geometry_tree(name: str):
    """A new geometry-node tree taking and giving one geometry: (tree, its input node, its
    output node)."""
    tree = bpy.data.node_groups.new(name, 'GeometryNodeTree')
    tree.interface.new_socket("Geometry", in_out='INPUT', socket_type='NodeSocketGeometry')
    tree.interface.new_socket("Geometry", in_out='OUTPUT', socket_type='NodeSocketGeometry')
    return tree, tree.nodes.new("NodeGroupInput"), tree.nodes.new("NodeGroupOutput")


def muscle_flag(tree):
    """A node whose "Attribute" output is each edge's muscle flag."""
    muscle = tree.nodes.new("GeometryNodeInputNamedAttribute")
    muscle.data_type = 'BOOLEAN'
    muscle.inputs["Name"].default_value = MUSCLE
    return muscle


def tubes_along_edges(tree, mesh, selection, profile, material, location=(0.0, 0.0)):
    """Tubes of the `profile` curve along the edges of `mesh` that `selection` picks, painted
    with `material` (all three are output sockets): the output socket of the painted tubes.
    Selecting edges before making curves keeps it exact on edges, where an edge attribute
    carried onto tube faces would bleed into its neighbours."""
    nodes, links = tree.nodes, tree.links
    to_curve = nodes.new("GeometryNodeMeshToCurve")
    links.new(mesh, to_curve.inputs["Mesh"])
    links.new(selection, to_curve.inputs["Selection"])
    to_mesh = nodes.new("GeometryNodeCurveToMesh")
    links.new(to_curve.outputs["Curve"], to_mesh.inputs["Curve"])
    links.new(profile, to_mesh.inputs["Profile Curve"])
    paint = nodes.new("GeometryNodeSetMaterial")
    paint.inputs["Material"].default_value = material
    links.new(to_mesh.outputs["Mesh"], paint.inputs["Geometry"])
    for k, node in enumerate((to_curve, to_mesh, paint)):
        node.location = (location[0] + 200 * k, location[1])
    return paint.outputs["Geometry"]
