"""A mesh object as a Creeper model and back (docs/formats.md, "In Blender"). Shared by every
operator.

The mapping, which scripts may rely on:
- vertex k is point k: object-local X and Z are the model's x and y (local Y is dropped; a mesh
  that is not flat in its local XZ plane is projected, with a warning);
- edge k is line k, in the mesh's edge order; faces only contribute their edges;
- the boolean EDGE attribute ``creeper_muscle`` marks muscles (absent = no muscles);
- the float POINT attribute ``creeper_mass`` is a vertex's mass in kg (absent or 0 = 1);
- the boolean POINT attribute ``creeper_fixed`` marks fixed points (infinite mass: anchors,
  pivots); their ``creeper_mass`` is ignored;
- the float EDGE attribute ``creeper_rigidity`` is a line's rigidity r (absent or 0 = the
  engine's default);
- the integer EDGE attribute ``creeper_pair`` is a pair id shared by the two muscles of a pair of
  limbs (0 or absent = none); the model keeps the pairs, not the ids' values.

A mass or rigidity of 0 is what Blender gives a vertex or edge added to a mesh that has the
attribute (F, extrude, Ctrl+J), and never a valid one: it reads as the default.

Blender stores coordinates and attributes as 32-bit floats. Each value is read back as the
shortest decimal that gives the same 32-bit float, so a model file whose numbers have up to seven
significant digits survives import and export exactly.

Errors are raised as ``MeshModelError`` with the engine's message re-worded for a mesh ("vertex 3",
"edge 5") and the offending vertex and edge indices, ready to select.
"""

from __future__ import annotations

import re

import bpy
import numpy as np

from ..creeper_addon import model as engine_model
from ..creeper_addon.model_check import pairs_from_ids
from .checks import value_or_report

MUSCLE = "creeper_muscle"
MASS = "creeper_mass"
FIXED = "creeper_fixed"
RIGIDITY = "creeper_rigidity"
PAIR = "creeper_pair"
MUSCLE_VIEW = "Creeper Muscles"
"""The geometry-nodes modifier that draws a creature's muscles (muscle_view)."""
BAKE_MODIFIER = "Creeper Bake"
"""The armature modifier through which a bake's rig moves the creature (bake)."""

# (name, domain, Blender data type, numpy dtype, value when the attribute is absent)
_ATTRIBUTES = {
    MUSCLE: ("EDGE", "BOOLEAN", bool, False),
    MASS: ("POINT", "FLOAT", np.float32, engine_model.DEFAULT_MASS),
    FIXED: ("POINT", "BOOLEAN", bool, False),
    RIGIDITY: ("EDGE", "FLOAT", np.float32, engine_model.DEFAULT_RIGIDITY),
    PAIR: ("EDGE", "INT", np.int32, 0),
}

_FLAT_TOLERANCE = 1e-5
"""Largest |local Y|, relative to the mesh's size, that still counts as flat (float32 noise)."""


class MeshModelError(Exception):
    """A mesh that is not a valid creature: `message` names the object and the vertex or edge;
    `vertices` and `edges` are the offending indices."""

    def __init__(self, message: str, vertices=(), edges=()):
        super().__init__(message)
        self.message = message
        self.vertices = tuple(vertices)
        self.edges = tuple(edges)

    def __str__(self) -> str:
        return self.message


_MESH_WORDS = [(re.compile(r"\bthe model\b"), "the mesh"),
               (re.compile(r"\bpoints\b"), "vertices"), (re.compile(r"\bpoint\b"), "vertex"),
               (re.compile(r"\blines\b"), "edges"), (re.compile(r"\bline\b"), "edge"),
               (re.compile(r"\(or 'fixed'\)"), f"(or marked fixed by {FIXED})")]


def mesh_terms(text: str) -> str:
    """The engine speaks of points and lines; on a mesh they are vertices and edges."""
    for pattern, word in _MESH_WORDS:
        text = pattern.sub(word, text)
    return text


def metres_per_unit() -> float:
    """Metres in one Blender unit of this scene (Scene > Units > Unit Scale; with no unit system
    Blender itself ignores the scale). The engine works in metres; meshes, bakes and previews are
    in Blender units."""
    units = bpy.context.scene.unit_settings
    return decimal(units.scale_length) if units.system != 'NONE' else 1.0


def model_name(obj) -> str:
    """The creature's name: the one it was imported with, else the object's, as the model text
    format holds it (words, no '#', which starts a comment there)."""
    settings = getattr(obj, "creeper", None)
    name = (settings.model_name if settings is not None else "") or obj.name
    return " ".join(name.replace("#", "No. ").split()) or "creature"


def model_from_object(obj) -> tuple[engine_model.Model, list[str]]:
    """The validated engine model of a mesh object, and its warnings (already in mesh terms).

    Works in edit mode too (the edit mesh is written to the object's data first). Raises
    MeshModelError for anything that cannot be simulated.
    """
    if obj is None or obj.type != 'MESH':
        what = "nothing is selected" if obj is None else f"{obj.name} is a {obj.type.lower()}"
        raise MeshModelError(f"{what}: a Creeper creature is a mesh object")
    if obj.mode != 'EDIT':
        return _model_from_mesh(obj, obj.data)
    # In edit mode the attributes' values live in the edit mesh, out of Python's reach in 4.2:
    # read a copy of the mesh data brought up to date.
    obj.update_from_editmode()
    mesh = obj.data.copy()
    try:
        return _model_from_mesh(obj, mesh)
    finally:
        bpy.data.meshes.remove(mesh)


def _model_from_mesh(obj, mesh):
    n_vertices, n_edges = len(mesh.vertices), len(mesh.edges)
    co = np.empty(n_vertices * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    lines = np.empty(n_edges * 2, dtype=np.int32)
    mesh.edges.foreach_get("vertices", lines)
    values = {name: _read_attribute(obj, mesh, name, n_vertices, n_edges)
              for name in _ATTRIBUTES}

    projected = ""
    unit = metres_per_unit()
    if n_vertices:
        size = max(float(np.ptp(co[:, [0, 2]], axis=0).max()), 1.0)
        depth = float(np.abs(co[:, 1]).max())
        if depth > _FLAT_TOLERANCE * size:
            projected = (f"the mesh is not flat in its local XZ plane (local Y reaches "
                         f"{depth * unit:.3g} m); it is projected onto that plane")
    warnings = [f"{obj.name}: warning: {projected}"] if projected else []
    ignored = [m.name for m in obj.modifiers if (m.show_viewport or m.show_render)
               and not (m.type == 'NODES' and m.name == MUSCLE_VIEW)
               and not (m.type == 'ARMATURE' and m.name.startswith(BAKE_MODIFIER))]
    if ignored:
        warnings.append(f"{obj.name}: warning: Creeper simulates the mesh as drawn, without "
                        f"its modifier{'s' * (len(ignored) > 1)} {', '.join(ignored)}")
    mass = _exact(values[MASS])
    mass[values[FIXED]] = np.inf
    try:
        model = engine_model.Model(
            name=model_name(obj), points=_exact(co[:, [0, 2]].astype(np.float64) * unit),
            lines=lines.reshape(-1, 2), mass=mass, rigidity=_exact(values[RIGIDITY]),
            muscle=values[MUSCLE], pairs=pairs_from_ids(values[PAIR]))
        found = engine_model.validate_model(model)
    except engine_model.ModelError as e:
        # A creature drawn in another view often fails because of the projection: say so.
        note = f" ({projected})" if projected else ""
        raise MeshModelError(f"{obj.name}: {mesh_terms(e.message)}{note}", e.points,
                             e.lines) from None
    warnings += [f"{obj.name}: {mesh_terms(w)}" for w in found]
    return model, warnings


def check_attribute(obj, mesh, name) -> None:
    """MeshModelError if the mesh has Creeper's attribute `name` with another domain or type (a
    Spreadsheet or a Store Named Attribute node can make one): Creeper neither reads nor
    overwrites it."""
    domain, data_type, _, _ = _ATTRIBUTES[name]
    attribute = mesh.attributes.get(name)
    if attribute is not None and (attribute.domain != domain or attribute.data_type != data_type):
        raise MeshModelError(
            f"{obj.name}: attribute {name} is {attribute.data_type.lower()} on the "
            f"{attribute.domain.lower()} domain; Creeper needs {data_type.lower()} on "
            f"{domain.lower()} (remove it or recreate it)")


def _read_attribute(obj, mesh, name, n_vertices, n_edges):
    domain, data_type, dtype, default = _ATTRIBUTES[name]
    n = n_vertices if domain == "POINT" else n_edges
    attribute = mesh.attributes.get(name)
    if attribute is None:
        return np.full(n, default, dtype=dtype)
    check_attribute(obj, mesh, name)
    values = np.empty(n, dtype=dtype)
    attribute.data.foreach_get("value", values)
    if data_type == "FLOAT":
        values[values == 0] = default      # an element added since (see the module docstring)
    return values


def decimal(value_f32) -> float:
    """A float property's value (32 bits: 0.01 reads back as 0.009999999776) as the shortest
    decimal that gives the same float32: the number typed and shown (see _exact)."""
    return float(_exact(value_f32))


def _exact(values_f32) -> np.ndarray:
    """Float32 values as the float64 of their shortest decimal (see the module's docstring)."""
    return np.asarray(values_f32, dtype=np.float32).astype(str).astype(np.float64)


def mesh_from_model(model: engine_model.Model, name: str) -> bpy.types.Mesh:
    """A new mesh datablock holding `model` (the inverse of model_from_object)."""
    mesh = bpy.data.meshes.new(name)
    co = np.zeros((model.n_points, 3), dtype=np.float32)
    unit = metres_per_unit()
    co[:, 0], co[:, 2] = model.points[:, 0] / unit, model.points[:, 1] / unit
    mesh.vertices.add(model.n_points)
    mesh.vertices.foreach_set("co", co.ravel())
    mesh.edges.add(model.n_lines)
    mesh.edges.foreach_set("vertices", model.lines.astype(np.int32).ravel())
    fixed = model.fixed
    mass = np.where(fixed, engine_model.DEFAULT_MASS, model.mass)
    for attribute, values in ((MUSCLE, model.muscle), (MASS, mass), (FIXED, fixed),
                              (RIGIDITY, model.rigidity)):
        write_attribute(mesh, attribute, values)
    if len(model.pairs):
        write_attribute(mesh, PAIR, pair_ids(model.pairs, model.n_lines))
    mesh.update()
    return mesh


def write_attribute(mesh, name, values) -> None:
    """Set one of Creeper's attributes on every element of its domain, creating it if needed."""
    domain, data_type, dtype, _ = _ATTRIBUTES[name]
    attribute = mesh.attributes.get(name)
    if attribute is None:
        attribute = mesh.attributes.new(name, data_type, domain)
    attribute.data.foreach_set("value", np.asarray(values, dtype=dtype))


def pair_ids(pairs, n_edges: int) -> np.ndarray:
    """creeper_pair of every edge for the model's pairs: ids 1, 2, ... in the pairs' order."""
    ids = np.zeros(n_edges, dtype=np.int32)
    for number, pair in enumerate(np.asarray(pairs).tolist(), start=1):
        ids[pair] = number
    return ids


def read_pairs(mesh) -> np.ndarray:
    """The pair id of every edge (object mode, as read_muscles)."""
    return _read_edge_attribute(mesh, PAIR)


def read_muscles(mesh) -> np.ndarray:
    """The muscle flag of every edge (object mode: in edit mode the mesh data is stale)."""
    return _read_edge_attribute(mesh, MUSCLE)


def _read_edge_attribute(mesh, name) -> np.ndarray:
    """One of Creeper's edge attributes; its default where it is absent or of another kind."""
    domain, data_type, dtype, default = _ATTRIBUTES[name]
    attribute = mesh.attributes.get(name)
    values = np.full(len(mesh.edges), default, dtype=dtype)
    if attribute is not None and attribute.domain == domain and attribute.data_type == data_type:
        attribute.data.foreach_get("value", values)
    return values


def select_elements(obj, vertices=(), edges=()) -> None:
    """Select exactly the given vertices and edges (and the vertices of those edges)."""
    mesh = obj.data
    editing = obj.mode == 'EDIT'
    if editing:
        bpy.ops.object.mode_set(mode='OBJECT')
    vertex_select = np.zeros(len(mesh.vertices), dtype=bool)
    edge_select = np.zeros(len(mesh.edges), dtype=bool)
    edge_select[list(edges)] = True
    vertex_select[list(vertices)] = True
    if len(edges):
        ends = np.empty(len(mesh.edges) * 2, dtype=np.int32)
        mesh.edges.foreach_get("vertices", ends)
        vertex_select[ends.reshape(-1, 2)[edge_select].ravel()] = True
    mesh.polygons.foreach_set("select", np.zeros(len(mesh.polygons), dtype=bool))
    mesh.edges.foreach_set("select", edge_select)
    mesh.vertices.foreach_set("select", vertex_select)
    mesh.update()
    if editing:
        bpy.ops.object.mode_set(mode='EDIT')


def model_or_report(operator, obj):
    """For operators: the object's model, or None after reporting why not as an ERROR (the
    operator then returns {'CANCELLED'}). Warnings are reported as WARNING."""
    return value_or_report(operator, MeshModelError, model_from_object, obj)
