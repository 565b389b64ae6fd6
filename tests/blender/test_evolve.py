"""Evolution from Blender: creeper.evolve runs the engine's `evolve --json` in a child process. In
background mode the operator returns when the run is over, through the same reader the modal
operator polls, so these tests drive the real path: process, JSON lines, files, properties."""

import importlib
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import warnings

import bpy
import numpy as np
import pytest
from mathutils import Matrix


def tiny(obj, generations=2, **settings):
    """Settings for a run of about a second."""
    values = dict(population=6, generations=generations, seconds=1.0, workers=1, seed=3)
    values.update(settings)
    for name, value in values.items():
        setattr(obj.creeper, name, value)
    return obj


def pixels(image):
    out = np.empty(image.size[0] * image.size[1] * 4, dtype=np.float32)
    image.pixels.foreach_get(out)
    return out


@pytest.fixture
def evolve_module(ext):
    """The live runs, as the evolve operator drives them."""
    return ext("operators.evolve_runs")


def _package(obj) -> str:
    return type(obj.creeper).__module__.split(".properties.")[0]


def drawn_model(obj):
    """(model, warnings) of the creature as the operators read it, in the installed extension."""
    return importlib.import_module(f"{_package(obj)}.operators.mesh_model").model_from_object(obj)


def new_run_dir(obj) -> str:
    """A new run folder, made where the evolve operator makes one."""
    return importlib.import_module(f"{_package(obj)}.operators.run_setup").new_run_dir(obj)


def test_background_evolution_fills_the_creatures_state(walker, ext, evolve_module, capfd):
    obj = tiny(walker())
    assert bpy.ops.creeper.evolve() == {'FINISHED'}
    printed = capfd.readouterr().out
    assert "Creeper walker: generation 1/2, best fitness" in printed
    assert "Creeper walker: generation 2/2, best fitness" in printed
    s = obj.creeper
    assert s.status == 'DONE' and s.generation == 2 and s.generations_total == 2
    assert s.message.startswith("Done: 2 generations")
    # The panel shows what simulated the run: the backend its checkpoint records.
    recorded = json.loads(open(os.path.join(s.run_dir, "checkpoint.json")).read())
    assert s.ran_on == recorded["settings"]["backend"] and s.ran_on in ("numpy", "numba")

    run_dir = s.run_dir
    assert os.path.dirname(run_dir) == ext("operators.run_setup").runs_root()
    for name in ("checkpoint.json", "history.json", "best.json", "model.txt"):
        assert os.path.isfile(os.path.join(run_dir, name))
    model, _ = ext("operators.mesh_model").model_from_object(obj)
    with open(os.path.join(run_dir, "model.txt")) as f:
        assert f.read() == ext("creeper_addon.model").format_model(model)

    history = json.loads(s.history)
    assert [len(g) for g in history["fitness"]] == [6, 6]
    assert s.best == pytest.approx(max(history["fitness"][-1]), rel=1e-6)
    assert s.mean == pytest.approx(np.mean(history["fitness"][-1]), rel=1e-6, abs=1e-6)
    genome = json.loads(s.best_genome)
    with open(os.path.join(run_dir, "best.json")) as f:
        assert genome == json.load(f)
    with open(os.path.join(run_dir, "best-ever.json")) as f:
        assert json.loads(s.best_ever_genome) == json.load(f)
    assert s.best_ever == pytest.approx(max(history["best"]), rel=1e-6)
    assert genome["model"]["muscles"] == 2 and genome["model"]["points"] == 5

    image = s.graph
    assert image is not None and image.packed_file is not None
    values = pixels(image)
    assert values.min() < 0.5 < values.max()
    assert tuple(image.preview.image_size) == tuple(image.size)


def test_resume_continues_the_run_and_the_graph_changes(walker):
    obj = tiny(walker())
    bpy.ops.creeper.evolve()
    s = obj.creeper
    run_dir, first = s.run_dir, json.loads(s.history)["fitness"]
    before = pixels(s.graph)
    s.generations = 4
    assert bpy.ops.creeper.evolve(resume=True) == {'FINISHED'}
    assert s.run_dir == run_dir and s.status == 'DONE' and s.generation == 4
    fitness = json.loads(s.history)["fitness"]
    assert len(fitness) == 4 and fitness[:2] == first
    assert not np.array_equal(pixels(s.graph), before)


def test_resume_refuses_settings_its_run_was_not_made_with(walker, mesh_state):
    """A resumed run goes on with its own settings, so a panel that says otherwise is refused
    rather than ignored; so is a resume with nothing left to evolve."""
    obj = tiny(walker())
    bpy.ops.creeper.evolve()
    obj.creeper.population = 9
    obj.creeper.generations = 3
    before = mesh_state(obj)
    with pytest.raises(RuntimeError, match="walker: its run was made with Population 6, not 9: "
                                           "set it back to resume"):
        bpy.ops.creeper.evolve(resume=True)
    made_with = obj.creeper.mutation
    obj.creeper.population, obj.creeper.mutation = 6, 0.3
    with pytest.raises(RuntimeError, match=f"its run was made with Mutation {made_with:g}, "
                                           "not 0.3"):
        bpy.ops.creeper.evolve(resume=True)
    obj.creeper.mutation = made_with
    obj.creeper.population = 6
    for asked, than in ((2, "as many as"), (1, "more than")):
        obj.creeper.generations = asked
        with pytest.raises(RuntimeError, match=f"walker: cannot resume: the run has 2 generations "
                                               f"done, {than} the {asked} asked for: generations "
                                               "count the run's total, so ask for more than 2"):
            bpy.ops.creeper.evolve(resume=True)
    obj.creeper.population, obj.creeper.generations = 9, 3
    assert mesh_state(obj) == before

    obj.creeper.population = 6
    assert bpy.ops.creeper.evolve(resume=True) == {'FINISHED'}
    assert [len(g) for g in json.loads(obj.creeper.history)["fitness"]] == [6, 6, 6]


def test_the_physics_panel_reaches_the_run_and_binds_its_resume(walker, mesh_state):
    obj = tiny(walker())
    obj.creeper.gravity, obj.creeper.drag, obj.creeper.self_collision = 1.62, 0.0, True
    assert bpy.ops.creeper.evolve() == {'FINISHED'}
    physics = json.loads(obj.creeper.best_genome)["settings"]["physics"]
    assert (physics["gravity"], physics["drag"], physics["self_collision"]) == (1.62, 0.0, True)
    obj.creeper.generations, obj.creeper.self_collision = 3, False
    before = mesh_state(obj)
    with pytest.raises(RuntimeError, match="its run was made with Self-Collision on, not off"):
        bpy.ops.creeper.evolve(resume=True)
    assert mesh_state(obj) == before
    obj.creeper.self_collision = True
    assert bpy.ops.creeper.evolve(resume=True) == {'FINISHED'}


def test_friction_is_infinite_by_default_reaches_the_run_and_binds_its_resume(walker, mesh_state):
    obj = tiny(walker())
    prop = obj.creeper.bl_rna.properties["friction_infinite"]
    assert obj.creeper.friction_infinite and prop.description.startswith(
        "Infinite: the paper's sticky contacts")
    assert bpy.ops.creeper.evolve() == {'FINISHED'}
    assert json.loads(obj.creeper.best_genome)["settings"]["physics"]["friction"] is None
    obj.creeper.generations, obj.creeper.friction_infinite, obj.creeper.friction = 3, False, 0.6
    before = mesh_state(obj)
    with pytest.raises(RuntimeError, match="its run was made with Friction inf, not 0.6"):
        bpy.ops.creeper.evolve(resume=True)
    assert mesh_state(obj) == before
    assert bpy.ops.creeper.evolve() == {'FINISHED'}          # a new run, on slippery ground
    assert json.loads(obj.creeper.best_genome)["settings"]["physics"]["friction"] == 0.6
    obj.creeper.friction = 0.8
    with pytest.raises(RuntimeError, match="its run was made with Friction 0.6, not 0.8"):
        bpy.ops.creeper.evolve(resume=True)


def test_settings_the_engine_would_refuse_start_nothing(walker, mesh_state):
    """Checked before anything starts, so the creature keeps its run, results and folder."""
    obj = tiny(walker())
    bpy.ops.creeper.evolve()
    obj.creeper.elites = 7
    before = mesh_state(obj)
    with pytest.raises(RuntimeError, match=r"walker: elites \(7\) cannot exceed the population "
                                           r"\(6\)"):
        bpy.ops.creeper.evolve()
    assert mesh_state(obj) == before
    # A creature drawn beyond the random terrain's end (420 m): the engine would refuse it.
    obj.creeper.elites = 1
    obj.data.transform(Matrix.Translation((1000.0, 0.0, 0.0)))
    before = mesh_state(obj)
    with pytest.raises(RuntimeError, match="walker: the random terrain covers x = -20 to 420 m, "
                                           "but the creature's points span x = 999.9 to 1000.5 m: "
                                           "draw it near the object's origin"):
        bpy.ops.creeper.evolve()
    assert mesh_state(obj) == before


def test_a_new_run_keeps_the_previous_gait_until_its_first_generation(walker, evolve_module):
    obj = tiny(walker())
    bpy.ops.creeper.evolve()
    kept = (obj.creeper.best_genome, obj.creeper.history)
    run = _long_run(evolve_module, obj, seconds=4.0)
    assert obj.creeper.generation == 0
    assert (obj.creeper.best_genome, obj.creeper.history) == kept
    assert bpy.ops.creeper.bake() == {'FINISHED'}
    _pump_until(evolve_module, run, lambda: obj.creeper.generation >= 1)
    assert obj.creeper.best_genome != kept[0]
    assert len(json.loads(obj.creeper.history)["fitness"]) == obj.creeper.generation >= 1
    bpy.ops.creeper.evolve_stop()
    _pump_to_end(evolve_module, run)


def test_two_creatures_keep_separate_runs(walker):
    first = tiny(walker("first"), seed=1)
    second = tiny(walker("second"), seed=2, population=8)
    bpy.context.view_layer.objects.active = first
    bpy.ops.creeper.evolve()
    kept = (first.creeper.run_dir, first.creeper.history, first.creeper.best_genome)
    bpy.context.view_layer.objects.active = second
    bpy.ops.creeper.evolve()
    assert (first.creeper.run_dir, first.creeper.history, first.creeper.best_genome) == kept
    assert second.creeper.run_dir != first.creeper.run_dir
    assert [len(g) for g in json.loads(second.creeper.history)["fitness"]] == [8, 8]
    assert first.creeper.graph != second.creeper.graph


def test_a_creature_without_muscles_is_refused(make_mesh, mesh_state):
    obj = make_mesh("limp", [(0, 0), (1, 0), (0, 1)], [(0, 1), (1, 2), (2, 0)])
    before = mesh_state(obj)
    with pytest.raises(RuntimeError, match="limp: the mesh has no muscles"):
        bpy.ops.creeper.evolve()
    assert mesh_state(obj) == before


def test_resume_without_a_run_is_refused(walker, mesh_state):
    obj = walker()
    before = mesh_state(obj)
    with pytest.raises(RuntimeError, match="walker: no checkpoint to resume"):
        bpy.ops.creeper.evolve(resume=True)
    assert mesh_state(obj) == before


def test_resume_refuses_a_mesh_that_no_longer_matches_its_run(walker):
    obj = tiny(walker())
    bpy.ops.creeper.evolve()
    mesh = obj.data
    mesh.vertices.add(1)
    mesh.vertices[-1].co = (0.2, 0, 2)
    mesh.edges.add(1)
    mesh.edges[-1].vertices = (2, 5)
    mesh.update()
    with pytest.raises(RuntimeError, match="the mesh no longer matches its run"):
        bpy.ops.creeper.evolve(resume=True)
    assert obj.creeper.status == 'DONE' and obj.creeper.generation == 2


def test_resume_refuses_a_moved_vertex_and_keeps_the_runs_model(walker):
    obj = tiny(walker())
    bpy.ops.creeper.evolve()
    model_file = os.path.join(obj.creeper.run_dir, "model.txt")
    with open(model_file) as f:
        drawn = f.read()
    obj.data.vertices[2].co.x += 0.05
    with pytest.raises(RuntimeError, match=r"the mesh no longer matches its run \(a vertex"):
        bpy.ops.creeper.evolve(resume=True)
    assert obj.creeper.status == 'DONE' and obj.creeper.generation == 2
    obj.data.vertices[2].co.x -= 0.05
    with open(model_file) as f:
        assert f.read() == drawn
    obj.creeper.generations = 3
    assert bpy.ops.creeper.evolve(resume=True) == {'FINISHED'}
    assert obj.creeper.generation == 3


def test_a_renamed_creature_resumes_its_run(walker):
    obj = tiny(walker())
    bpy.ops.creeper.evolve()
    obj.name = "strider"
    obj.creeper.generations = 3
    assert bpy.ops.creeper.evolve(resume=True) == {'FINISHED'}
    assert obj.creeper.status == 'DONE' and obj.creeper.generation == 3


def test_a_creature_and_its_copy_never_resume_one_run(walker, mesh_state):
    """Names can change (a renamed creature resumes), so neither may go on with the run both
    point at until the copy has one of its own."""
    original = tiny(walker())
    bpy.ops.creeper.evolve()
    bpy.ops.object.duplicate()
    copy = tiny(bpy.context.active_object, generations=3)
    original.name = "renamed"
    copy.name = "walker"
    assert copy.creeper.run_dir == original.creeper.run_dir
    for obj, other in ((copy, "renamed"), (original, "walker")):
        bpy.context.view_layer.objects.active = obj
        obj.creeper.generations = 3
        before = mesh_state(obj)
        with pytest.raises(RuntimeError, match=f"{obj.name} shares its run with {other} "
                                               r"\(one is a copy\)"):
            bpy.ops.creeper.evolve(resume=True)
        assert mesh_state(obj) == before
    bpy.context.view_layer.objects.active = copy
    assert bpy.ops.creeper.evolve() == {'FINISHED'}
    assert copy.creeper.run_dir != original.creeper.run_dir

    bpy.context.view_layer.objects.active = original
    assert bpy.ops.creeper.evolve(resume=True) == {'FINISHED'}
    assert original.creeper.generation == 3


def test_a_copys_run_draws_a_graph_of_its_own(walker):
    """Shift+D copies the graph's pointer; the copy's run must not draw over the original's."""
    original = tiny(walker())
    bpy.ops.creeper.evolve()
    drawn = pixels(original.creeper.graph)
    bpy.ops.object.duplicate()
    copy = tiny(bpy.context.active_object, generations=3, seed=9)
    assert bpy.ops.creeper.evolve() == {'FINISHED'}
    assert copy.creeper.graph != original.creeper.graph
    assert copy.creeper.graph.name == f"Creeper Fitness {copy.name}"
    assert np.array_equal(pixels(original.creeper.graph), drawn)
    assert not np.array_equal(pixels(copy.creeper.graph), drawn)


def test_a_broken_checkpoint_is_refused_before_anything_starts(walker, mesh_state):
    obj = tiny(walker())
    bpy.ops.creeper.evolve()
    checkpoint = os.path.join(obj.creeper.run_dir, "checkpoint.json")
    with open(checkpoint, "w") as f:
        f.write('{"format": "creeper-checkpoint", "vers')
    obj.creeper.generations = 3
    before = mesh_state(obj)
    with pytest.raises(RuntimeError, match=r"walker: cannot resume: .*checkpoint\.json:1: not a "
                                           r"valid checkpoint file"):
        bpy.ops.creeper.evolve(resume=True)
    assert mesh_state(obj) == before and obj.creeper.status == 'DONE'
    with open(checkpoint) as f:
        assert f.read() == '{"format": "creeper-checkpoint", "vers'


def test_a_failing_evolution_is_reported_with_the_engines_message(walker, evolve_module):
    """What the child says when it refuses to run reaches the creature's state."""
    obj = tiny(walker(), elites=7)
    model, _ = drawn_model(obj)
    run = evolve_module.start_run(obj, model, new_run_dir(obj))
    _pump_to_end(evolve_module, run)
    assert obj.creeper.status == 'ERROR'
    assert obj.creeper.message == ("Evolution failed (exit code 2): elites (7) cannot exceed "
                                   "the population (6)")


def _long_run(evolve_module, obj, **settings):
    """A live run that goes on until stopped, started as the operator starts one."""
    tiny(obj, generations=100000, **settings)
    model, _ = drawn_model(obj)
    return evolve_module.start_run(obj, model, new_run_dir(obj))


def _pump_until(evolve_module, run, reached, seconds=60.0):
    """Apply the run's events until reached() holds; fails if the run ends first or it takes
    longer than `seconds` (a dead child must fail the test, not hang it)."""
    deadline = time.monotonic() + seconds
    while not reached():
        going = evolve_module.pump(run, timeout=0.5)
        assert going or reached(), "the run ended first"
        assert time.monotonic() < deadline


def _pump_to_end(evolve_module, run, seconds=60.0):
    """Apply the run's events until it has ended."""
    deadline = time.monotonic() + seconds
    while evolve_module.pump(run, timeout=0.5):
        assert time.monotonic() < deadline


def test_reading_never_blocks_and_stop_keeps_a_resumable_checkpoint(walker, evolve_module):
    obj = walker()
    run = _long_run(evolve_module, obj, seconds=4.0)
    quick_polls, deadline = 0, time.monotonic() + 60
    while obj.creeper.generation < 2:
        assert time.monotonic() < deadline
        start = time.perf_counter()
        assert evolve_module.pump(run)
        quick_polls += time.perf_counter() - start < 0.02
        time.sleep(0.01)
    # A generation takes a good fraction of a second here: a poll that waited for output
    # could not have returned quickly this often.
    assert quick_polls >= 10
    assert obj.creeper.status == 'RUNNING' and json.loads(obj.creeper.history)["fitness"]
    assert obj.creeper.graph is not None

    bpy.ops.creeper.evolve_stop()
    _pump_to_end(evolve_module, run)
    assert run.process.process.returncode == 130
    assert obj.creeper.status == 'STOPPED'
    assert obj.creeper.message == f"Stopped after generation {obj.creeper.generation}"
    assert os.path.isfile(os.path.join(obj.creeper.run_dir, "checkpoint.json"))

    done = obj.creeper.generation
    obj.creeper.generations = done + 1
    assert bpy.ops.creeper.evolve(resume=True) == {'FINISHED'}
    assert obj.creeper.generation == done + 1
    assert len(json.loads(obj.creeper.history)["fitness"]) == done + 1


def test_one_creature_evolves_while_another_is_edited(walker, evolve_module):
    busy, other = walker("busy"), walker("other")
    run = _long_run(evolve_module, busy)
    bpy.context.view_layer.objects.active = other
    assert bpy.ops.creeper.evolve_stop.poll() is False
    assert bpy.ops.creeper.check_model() == {'FINISHED'}
    assert bpy.ops.creeper.settings_preset(preset='QUICK') == {'FINISHED'}
    bpy.context.view_layer.objects.active = busy
    with pytest.raises(RuntimeError, match="The creature is already evolving: Stop it first"):
        bpy.ops.creeper.evolve()
    population = busy.creeper.population
    with pytest.raises(RuntimeError, match="The creature is evolving"):
        bpy.ops.creeper.settings_preset(preset='LONG')
    assert busy.creeper.population == population
    bpy.ops.creeper.evolve_stop()
    _pump_to_end(evolve_module, run)
    assert busy.creeper.status == 'STOPPED' and other.creeper.status == 'NONE'


def test_opening_another_file_stops_a_running_evolution(walker, evolve_module):
    obj = walker()
    run = _long_run(evolve_module, obj)
    assert not bpy.ops.creeper.evolve.poll()
    bpy.ops.wm.read_homefile(app_template="")
    assert evolve_module.active_runs() == []
    assert run.process.process.poll() is not None


def _gone(pid, seconds=20.0):
    """True once `pid` has exited (a zombie waiting for a reaper counts as exited)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            with open(f"/proc/{pid}/stat") as f:
                if f.read().rsplit(")", 1)[1].split()[0] in "ZX":
                    return True
        except FileNotFoundError:
            return True
        time.sleep(0.1)
    return False


FRESH_BLENDER = """
import json, os, sys
import bpy
bpy.ops.preferences.addon_enable(module={package!r})
"""


def _fresh_blender(package, body, *args):
    """Run `body` in a new Blender (bpy) process with the same user folders; its stdout's last
    line is returned as JSON."""
    # os._exit: bpy 4.2 as a module segfaults at exit once a Python class was registered.
    script = (FRESH_BLENDER.format(package=package) + textwrap.dedent(body)
              + "\nsys.stdout.flush()\nos._exit(0)\n")
    result = subprocess.run([sys.executable, "-c", script, *args], capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    return json.loads(result.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(sys.platform == "win32", reason="uses /proc and signals")
@pytest.mark.parametrize("how", ["quit", "killed"])
def test_blender_leaves_no_evolution_process_behind(installed, how):
    body = f"""
    import importlib, signal
    evolve = importlib.import_module({installed!r} + ".operators.evolve_runs")
    setup = importlib.import_module({installed!r} + ".operators.run_setup")
    mesh_model = importlib.import_module({installed!r} + ".operators.mesh_model")
    bpy.ops.creeper.add_model(model="biped")
    obj = bpy.context.active_object
    # A generation of a minute or more: the run writes nothing while Blender goes, so only its
    # watch of its stdin (or the stop on quitting) can end it in time.
    for k, v in dict(population=6, generations=100000, seconds=3600.0, workers=1).items():
        setattr(obj.creeper, k, v)
    model = mesh_model.model_from_object(obj)[0]
    run = evolve.start_run(obj, model, setup.new_run_dir(obj))
    while not os.path.exists(os.path.join(run.run_dir, "checkpoint.json")):
        evolve.pump(run, timeout=0.2)
    print(json.dumps(run.process.process.pid), flush=True)
    if {how!r} == "killed":
        os.kill(os.getpid(), signal.SIGKILL)
    """
    script = FRESH_BLENDER.format(package=installed) + textwrap.dedent(body)
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                            timeout=300)
    pid = json.loads(result.stdout.strip().splitlines()[-1])
    if how == "killed":
        assert result.returncode == -signal.SIGKILL
        assert _gone(pid, seconds=20.0)  # its stdin closed with Blender
    else:
        # bpy 4.2 as a module segfaults at exit, after Python's exit handlers, once any Python
        # class has been registered; 5.x exits cleanly.
        assert result.returncode in (0, -signal.SIGSEGV), result.stderr[-2000:]
        assert _gone(pid, seconds=2.0)  # stopped and waited for before Blender went


def test_a_saved_run_reopens_in_a_fresh_blender_and_resumes(walker, installed, tmp_path):
    obj = tiny(walker())
    bpy.ops.creeper.evolve()
    s = obj.creeper
    saved = {"run_dir": s.run_dir, "history": s.history, "best_genome": s.best_genome,
             "generation": s.generation, "status": s.status, "population": s.population,
             "graph": pixels(s.graph)[::97].tolist()}
    blend = str(tmp_path / "creature.blend")
    bpy.ops.wm.save_as_mainfile(filepath=blend)

    body = """
    import numpy as np
    bpy.ops.wm.open_mainfile(filepath=sys.argv[1])
    obj = bpy.data.objects["walker"]
    s = obj.creeper
    image = s.graph
    values = np.empty(image.size[0] * image.size[1] * 4, dtype=np.float32)
    image.pixels.foreach_get(values)
    preview = image.preview
    reopened = {"run_dir": s.run_dir, "history": s.history, "best_genome": s.best_genome,
                "generation": s.generation, "status": s.status, "population": s.population,
                "graph": values[::97].tolist(), "preview": list(preview.image_size)}
    bpy.context.view_layer.objects.active = obj
    s.generations = 3
    bpy.ops.creeper.evolve(resume=True)
    print(json.dumps({"reopened": reopened, "after": [s.generation, s.status, s.run_dir,
                                                      len(json.loads(s.history)["fitness"])]}))
    """
    out = _fresh_blender(installed, body, blend)
    assert out["reopened"] == {**saved, "preview": list(s.graph.size)}
    assert out["after"] == [3, "DONE", saved["run_dir"], 3]


@pytest.fixture
def preferences(installed):
    prefs = bpy.context.preferences.addons[installed].preferences
    yield prefs
    prefs.runs_folder = ""


def test_runs_go_to_the_runs_folder_chosen_in_the_preferences(walker, preferences, tmp_path,
                                                              mesh_state):
    """Blender deletes the extension's user folder on uninstall, so a Runs Folder keeps runs."""
    preferences.runs_folder = str(tmp_path / "kept runs")
    tiny(walker(), generations=1)
    assert bpy.ops.creeper.evolve() == {'FINISHED'}
    run_dir = bpy.context.active_object.creeper.run_dir
    assert os.path.dirname(run_dir) == str(tmp_path / "kept runs")
    assert os.path.isfile(os.path.join(run_dir, "checkpoint.json"))

    (tmp_path / "a file").write_text("")
    preferences.runs_folder = str(tmp_path / "a file")
    obj = bpy.context.active_object
    before = mesh_state(obj)
    with pytest.raises(RuntimeError, match="a file: cannot create the run folder: File exists"):
        bpy.ops.creeper.evolve()
    assert mesh_state(obj) == before
    with warnings.catch_warnings():     # Blender 5 warns of the // itself, and keeps it
        warnings.simplefilter("ignore")
        preferences.runs_folder = "//runs"
    with pytest.raises(RuntimeError, match="//runs: cannot create the run folder: a Runs Folder "
                                           "serves every .blend, so it cannot be relative"):
        bpy.ops.creeper.evolve()
    assert mesh_state(obj) == before


def test_nothing_is_written_inside_the_extension_folder(walker, installed):
    folder = os.path.dirname(importlib.import_module(installed).__file__)

    def listing():
        return sorted((os.path.relpath(os.path.join(d, f), folder), os.path.getmtime(
            os.path.join(d, f))) for d, dirs, files in os.walk(folder) for f in files)

    before = listing()
    tiny(walker())
    assert bpy.ops.creeper.evolve() == {'FINISHED'}
    assert listing() == before
    # Not even bytecode, from Blender or from the evolution processes of earlier tests.
    assert not [d for d, _, _ in os.walk(folder) if "__pycache__" in d]


def test_a_file_saved_during_a_run_reopens_as_interrupted_and_resumes(walker, evolve_module,
                                                                      installed, tmp_path):
    obj = walker()
    run = _long_run(evolve_module, obj)
    _pump_until(evolve_module, run, lambda: obj.creeper.generation >= 1)
    blend = str(tmp_path / "busy.blend")
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    saved_generation = obj.creeper.generation
    _pump_until(evolve_module, run, lambda: obj.creeper.generation > saved_generation)
    evolve_module.stop_all()
    with open(os.path.join(obj.creeper.run_dir, evolve_module.CHECKPOINT_FILE),
              encoding="utf-8") as f:
        reached = json.load(f)["generation"]

    body = """
    bpy.ops.wm.open_mainfile(filepath=sys.argv[1])
    obj = bpy.data.objects["walker"]
    s = obj.creeper
    reopened = [s.status, s.message, s.generation]
    bpy.context.view_layer.objects.active = obj
    s.generations = s.generation + 20
    bpy.ops.creeper.evolve(resume=True)
    print(json.dumps({"reopened": reopened, "after": [s.status, s.generation]}))
    """
    out = _fresh_blender(installed, body, blend)
    # The run went on after the save: the creature shows its checkpoint, where Resume goes on.
    assert reached > saved_generation
    assert out["reopened"] == ['INTERRUPTED', f"Interrupted after generation {reached}", reached]
    assert out["after"] == ['DONE', reached + 20]


def test_a_file_saved_during_a_run_that_then_finished_reopens_done(walker, evolve_module,
                                                                   tmp_path):
    obj = tiny(walker(), generations=10)
    model, _ = drawn_model(obj)
    run = evolve_module.start_run(obj, model, new_run_dir(obj))
    _pump_until(evolve_module, run, lambda: obj.creeper.generation >= 1)
    assert obj.creeper.status == 'RUNNING'
    blend = str(tmp_path / "busy.blend")
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    _pump_to_end(evolve_module, run)
    done = obj.creeper.message
    assert obj.creeper.status == 'DONE' and done.startswith("Done: 10 generations")

    bpy.ops.wm.open_mainfile(filepath=blend)
    s = bpy.data.objects["walker"].creeper
    # Its run ended after the save: the folder says so, and there is nothing to resume.
    assert (s.status, s.message, s.generation, s.generations_total) == ('DONE', done, 10, 10)


def _resumed_for_more(evolve_module, obj, generations):
    """A run of `obj` evolved to its end, then resumed for `generations` in all."""
    assert bpy.ops.creeper.evolve() == {'FINISHED'}
    obj.creeper.generations = generations
    model, _ = drawn_model(obj)
    return evolve_module.start_run(obj, model, obj.creeper.run_dir, resume=True)


def test_a_resumed_run_shows_the_generations_it_was_asked_for(walker, evolve_module):
    obj = tiny(walker(), generations=2)
    run = _resumed_for_more(evolve_module, obj, 4)
    seen, deadline = [], time.monotonic() + 60
    while evolve_module.pump(run, timeout=0.5):
        seen.append((obj.creeper.generation, obj.creeper.generations_total))
        assert time.monotonic() < deadline
    # Never "Generation 2 / 2" for a run on its way to 4, also before its first new generation.
    assert seen and {total for _, total in seen} == {4}
    assert (obj.creeper.status, obj.creeper.generation) == ('DONE', 4)


def test_a_file_saved_as_a_resume_began_reopens_interrupted(walker, evolve_module, tmp_path):
    """Saved and cut off before the resumed run wrote its folder: the folder says 2 of 2, done,
    but 6 were asked for."""
    obj = tiny(walker(), generations=2)
    run = _resumed_for_more(evolve_module, obj, 6)
    blend = str(tmp_path / "resuming.blend")
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    os.kill(run.process.process.pid, signal.SIGKILL)
    _pump_to_end(evolve_module, run)

    bpy.ops.wm.open_mainfile(filepath=blend)
    s = bpy.data.objects["walker"].creeper
    assert (s.status, s.generation, s.generations_total) == ('INTERRUPTED', 2, 6)
    assert s.message == "Interrupted after generation 2"


def test_deleting_an_evolving_creature_stops_its_run(walker, evolve_module):
    obj = walker()
    run = _long_run(evolve_module, obj)
    _pump_until(evolve_module, run, lambda: obj.creeper.generation >= 1)
    bpy.data.objects.remove(obj)
    _pump_to_end(evolve_module, run)
    assert run.process.process.returncode == 130


def _next_checkpoint(evolve_module, run, seconds=60.0):
    """Wait for the run's next checkpoint to land; its path."""
    deadline = time.monotonic() + seconds
    checkpoint = os.path.join(run.run_dir, evolve_module.CHECKPOINT_FILE)
    # Each atomic write is a new file: a new inode, whatever the clock's resolution.
    written = os.stat(checkpoint).st_ino
    while os.stat(checkpoint).st_ino == written:
        assert time.monotonic() < deadline
    return checkpoint


def test_a_crashed_evolution_is_reported_and_its_checkpoint_resumes(walker, evolve_module):
    obj = walker()
    run = _long_run(evolve_module, obj)
    _pump_until(evolve_module, run, lambda: obj.creeper.generation >= 1)
    # Killed as soon as a checkpoint lands, likely before its generation event is printed.
    checkpoint = _next_checkpoint(evolve_module, run)
    os.kill(run.process.process.pid, signal.SIGKILL)
    _pump_to_end(evolve_module, run)
    s = obj.creeper
    assert s.status == 'ERROR'
    assert s.message.startswith(f"Evolution failed (exit code {-signal.SIGKILL})")
    with open(checkpoint, encoding="utf-8") as f:
        assert s.generation == json.load(f)["generation"]
    reached = json.loads(s.history)["fitness"]
    assert len(reached) == s.generation
    s.generations = len(reached) + 1
    assert bpy.ops.creeper.evolve(resume=True) == {'FINISHED'}
    assert s.status == 'DONE' and s.generation == len(reached) + 1


def _run_state(obj):
    s = obj.creeper
    return (s.run_dir, s.status, s.message, s.generation, s.generations_total, s.best, s.mean,
            s.best_genome, s.history)


def _evolving_after_an_undo_step(walker, evolve_module, *others):
    """Creature "busy" (and `others`) added in an undo step, then evolving past generation 1:
    (busy, its run)."""
    walker("busy")
    for name in others:
        walker(name)
    bpy.ops.ed.undo_push(message="Add creatures")
    busy = bpy.data.objects["busy"]
    run = _long_run(evolve_module, busy)
    _pump_until(evolve_module, run, lambda: busy.creeper.generation >= 1)
    return busy, run


def test_undoing_an_edit_keeps_what_the_run_wrote_since(walker, evolve_module):
    """A run writes into its creature from outside Blender's undo steps: Ctrl+Z on an edit made
    during the run (or after it) takes back the edit, not the run's state and results."""
    busy, run = _evolving_after_an_undo_step(walker, evolve_module, "other")
    other = bpy.data.objects["other"]
    other.location.x = 2.0
    bpy.ops.ed.undo_push(message="Move")

    live = _run_state(busy)
    assert bpy.ops.ed.undo() == {'FINISHED'}
    busy, other = bpy.data.objects["busy"], bpy.data.objects["other"]
    assert other.location.x == 0.0
    assert _run_state(busy) == live and busy.creeper.status == 'RUNNING'

    bpy.context.view_layer.objects.active = busy
    bpy.ops.creeper.evolve_stop()
    _pump_to_end(evolve_module, run)
    ended = _run_state(busy)
    assert busy.creeper.status == 'STOPPED' and busy.creeper.best_genome
    assert bpy.ops.ed.redo() == {'FINISHED'}
    busy, other = bpy.data.objects["busy"], bpy.data.objects["other"]
    assert other.location.x == 2.0
    assert _run_state(busy) == ended
    assert bpy.ops.ed.undo() == {'FINISHED'}
    busy = bpy.data.objects["busy"]
    assert _run_state(busy) == ended
    assert busy.creeper.graph is not None
    bpy.context.view_layer.objects.active = busy
    tiny(busy, generations=ended[3] + 1)     # the undo took back the settings typed for the run
    assert bpy.ops.creeper.evolve(resume=True) == {'FINISHED'}
    assert busy.creeper.generation == ended[3] + 1


def test_undoing_the_deletion_of_an_evolving_creature_brings_it_back_interrupted(walker,
                                                                                evolve_module):
    busy, run = _evolving_after_an_undo_step(walker, evolve_module)
    shown = busy.creeper.generation
    bpy.data.objects.remove(busy)
    bpy.ops.ed.undo_push(message="Delete")
    # The run gets a generation further before it learns that its creature is gone.
    checkpoint = _next_checkpoint(evolve_module, run)
    _pump_to_end(evolve_module, run)      # the run stops: its creature is gone
    with open(checkpoint, encoding="utf-8") as f:
        reached = json.load(f)["generation"]

    assert bpy.ops.ed.undo() == {'FINISHED'}
    busy = bpy.data.objects["busy"]
    # It shows its checkpoint, where Resume goes on, not the generation it last heard of.
    assert reached > shown
    assert busy.creeper.status == 'INTERRUPTED' and busy.creeper.generation == reached
    assert busy.creeper.message == f"Interrupted after generation {reached}"
    bpy.context.view_layer.objects.active = busy
    tiny(busy, generations=reached + 3)
    assert bpy.ops.creeper.evolve(resume=True) == {'FINISHED'}
    assert busy.creeper.status == 'DONE'
