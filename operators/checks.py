"""What every operator checks and how it reports: the active creature, whether it may run (not
previewing, local), and errors and warnings as operator reports."""

from __future__ import annotations

from .evolve_runs import run_of

previews = {}
"""Live previews by the session_uid of the creature whose mesh they are moving (see preview.py):
while one runs, the mesh is not the drawn creature, so nothing may run or bake from it."""


def active_mesh(context):
    """The active object if it is a mesh (a creature, maybe), else None."""
    obj = context.active_object
    return obj if obj is not None and obj.type == 'MESH' else None


def idle_creature_poll(cls, context, evolving_message: str) -> bool:
    """creature_poll, and the creature is not evolving (else `evolving_message` says so)."""
    if not creature_poll(cls, context):
        return False
    if run_of(context.active_object) is not None:
        cls.poll_message_set(evolving_message)
        return False
    return True


def creature_poll(cls, context, select_message: str = "Select the creature's mesh",
                  previewing_message: str = "Stop the creature's preview first (Esc)",
                  object_mode: bool = False, local: bool = True) -> bool:
    """Poll of the operators that run a creature: its mesh is active (in Object Mode if asked),
    not previewing nor sharing its mesh with a creature that is, and (if asked) local;
    otherwise say which, through the operator's poll message."""
    obj = active_mesh(context)
    if obj is None or (object_mode and context.mode != 'OBJECT'):
        cls.poll_message_set(select_message)
        return False
    if obj.session_uid in previews:
        cls.poll_message_set(previewing_message)
        return False
    previewing = _previewing(obj.data)
    if previewing is not None:
        # A linked duplicate (Alt+D) shows the preview's simulated frame as much as its creature.
        cls.poll_message_set(f"{obj.name} shares its mesh with {previewing.name}, which is "
                             "previewing: stop its preview first (Esc)")
        return False
    library = _library_of(obj) if local else None
    if library is not None:
        # A linked creature's run and bake could not be saved with this file.
        cls.poll_message_set(f"{obj.name} comes from {library.filepath}: make it local first "
                             "(Object > Relations > Make Local > Selected Objects and Data)")
        return False
    return True


def _previewing(mesh):
    """The creature previewing on `mesh`, or None."""
    return next((session.creature for session in previews.values() if session.mesh == mesh),
                None)


def _library_of(obj):
    """The library a linked or overridden object (or its mesh) comes from, None if local."""
    if obj.override_library is not None and obj.override_library.reference is not None:
        return obj.override_library.reference.library
    return obj.library or obj.data.library


def report_warnings(operator, warnings) -> None:
    for warning in warnings:
        operator.report({'WARNING'}, warning)


def value_or_report(operator, errors, function, *args):
    """For operators: the value of `function(*args)`, which returns (value, warnings), with its
    warnings reported as WARNING; or None after reporting one of `errors` it raised as an ERROR
    (the operator then returns {'CANCELLED'})."""
    try:
        value, warnings = function(*args)
    except errors as e:
        operator.report({'ERROR'}, str(e))
        return None
    report_warnings(operator, warnings)
    return value
