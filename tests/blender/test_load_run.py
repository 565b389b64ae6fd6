"""creeper.load_run in real Blender: a run made by the engine's own command line (as on another
machine or a farm) comes into the bundled creature, and Bake, the panel and Evolve work from it as
after an evolution in Blender; what was not evolved for the mesh is refused and changes nothing."""

import json
import os
import shutil
import subprocess
import sys

import bpy
import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BIPED = os.path.join(ROOT, "models", "biped.txt")
FPS = 24
RUN = {"population": 6, "generations": 3, "seconds": 2.0, "seed": 4}


def engine(*args):
    result = subprocess.run([sys.executable, "-m", "creeper_addon", *map(str, args)], cwd=ROOT,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return result


def read(path):
    with open(path) as f:
        return json.load(f)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A run folder of the bundled biped, written by `python -m creeper_addon evolve`."""
    out = tmp_path_factory.mktemp("cli") / "biped"
    flags = [x for name, value in RUN.items() for x in (f"--{name}", value)]
    engine("evolve", BIPED, "--out", out, *flags, "--workers", "1")
    return str(out)


def add(model="biped"):
    assert bpy.ops.creeper.add_model(model=model) == {'FINISHED'}
    creature = bpy.context.active_object
    creature.modifiers["Creeper Muscles"].show_viewport = False   # every vertex a point
    bpy.context.scene.render.fps, bpy.context.scene.render.fps_base = FPS, 1.0
    return creature


def drawing_plane(obj):
    """The evaluated (baked, deformed) mesh's vertices in the creature's local XZ plane."""
    evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    try:
        return np.array([v.co[:] for v in evaluated.to_mesh().vertices])[:, [0, 2]]
    finally:
        evaluated.to_mesh_clear()


def test_a_command_line_run_loads_into_the_creature_and_bakes_its_gait(run_dir, tmp_path):
    creature = add()
    assert bpy.ops.creeper.load_run(filepath=run_dir) == {'FINISHED'}
    s = creature.creeper
    assert json.loads(s.best_genome) == read(os.path.join(run_dir, "best.json"))
    history = json.loads(s.history)
    assert history == read(os.path.join(run_dir, "history.json"))
    assert (s.status, s.generation, s.generations_total) == ('LOADED', 3, 3)
    assert s.best == pytest.approx(max(history["fitness"][-1]), rel=1e-6)
    assert s.mean == pytest.approx(np.mean(history["fitness"][-1]), rel=1e-6, abs=1e-6)
    assert s.loaded_from == run_dir and run_dir in s.message and s.run_dir == ""
    assert s.graph is not None and s.graph.packed_file is not None
    ever = read(os.path.join(run_dir, "best-ever.json"))
    assert json.loads(s.best_ever_genome) == ever
    assert (s.best_ever, s.best_ever_generation) == (pytest.approx(ever["fitness"]),
                                                     ever["generation"])
    assert s.best_ever >= s.best and s.best_ever == pytest.approx(max(history["best"]))
    # The panel shows the run's settings, as after an evolution in Blender.
    assert (s.population, s.generations, s.seconds, s.seed) == tuple(RUN.values())

    # Bake: the creature walks the engine's own replay of the run's champion.
    creature.creeper_bake.seconds, creature.creeper_bake.ground = 2.0, 'FLAT'
    assert bpy.ops.creeper.bake() == {'FINISHED'}
    traj = tmp_path / "traj.json"
    engine("simulate", BIPED, "--genome", os.path.join(run_dir, "best.json"), "--seconds", 2,
           "--fps", FPS, "--terrain", "flat", "--out", traj)
    frames = np.array(read(traj)["frames"])
    frames = frames.reshape(len(frames), -1, 2)
    scene = bpy.context.scene
    assert scene.frame_end - scene.frame_start + 1 == len(frames)
    assert np.ptp(frames[..., 0]) > 0.01, "the champion should move"
    for k in (0, len(frames) // 2, len(frames) - 1):
        scene.frame_set(scene.frame_start + k)
        assert np.abs(drawing_plane(creature) - frames[k]).max() < 1e-4


def test_bake_and_preview_take_the_best_ever_champion_when_chosen(run_dir, tmp_path, mesh_state):
    other = tmp_path / "other"
    engine("evolve", BIPED, "--out", other, "--population", 6, "--generations", 1, "--seconds",
           1, "--seed", 6, "--workers", 1)
    creature = add()
    assert bpy.ops.creeper.load_run(filepath=run_dir) == {'FINISHED'}
    # Another champion of the same creature stands in for an earlier, better one.
    creature.creeper.best_ever_genome = (other / "best.json").read_text()
    settings = creature.creeper_bake
    settings.gait, settings.seconds, settings.ground = 'BEST_EVER', 1.0, 'FLAT'
    assert bpy.ops.creeper.bake() == {'FINISHED'}
    traj = tmp_path / "traj.json"
    engine("simulate", BIPED, "--genome", other / "best.json", "--seconds", 1, "--fps", FPS,
           "--terrain", "flat", "--out", traj)
    frames = np.array(read(traj)["frames"])
    last = frames[-1].reshape(-1, 2)
    latest = tmp_path / "latest.json"
    engine("simulate", BIPED, "--genome", os.path.join(run_dir, "best.json"), "--seconds", 1,
           "--fps", FPS, "--terrain", "flat", "--out", latest)
    assert np.abs(np.array(read(latest)["frames"])[-1].reshape(-1, 2) - last).max() > 1e-3
    scene = bpy.context.scene
    scene.frame_set(scene.frame_end)
    assert np.abs(drawing_plane(creature) - last).max() < 1e-4
    assert bpy.ops.creeper.preview(seconds=0.5, frames=3) == {'FINISHED'}

    creature.creeper.best_ever_genome = ""      # as after loading a lone genome
    before = mesh_state(creature)
    with pytest.raises(RuntimeError, match="biped has no best ever champion"):
        bpy.ops.creeper.bake()
    assert mesh_state(creature) == before


def test_best_json_brings_its_folders_history(run_dir):
    creature = add()
    assert bpy.ops.creeper.load_run(filepath=os.path.join(run_dir, "best.json")) == {'FINISHED'}
    assert json.loads(creature.creeper.history)["fitness"] == \
        read(os.path.join(run_dir, "history.json"))["fitness"]
    assert creature.creeper.graph is not None


def test_a_copied_best_json_loads_alone_and_previews(run_dir, tmp_path):
    creature = add()
    path = tmp_path / "champion.json"
    shutil.copy(os.path.join(run_dir, "best.json"), path)
    assert bpy.ops.creeper.load_run(filepath=str(path)) == {'FINISHED'}
    s = creature.creeper
    assert s.history == "" and s.graph is None and s.generation == 3
    assert s.best_ever_genome == "" and s.best_ever == 0.0
    assert s.best == pytest.approx(read(path)["fitness"])
    assert bpy.ops.creeper.preview(seconds=0.5, frames=4) == {'FINISHED'}


def test_evolve_after_loading_repeats_the_run(run_dir):
    """The panel holds the run's settings, so Evolve in Blender makes the same run bit for bit."""
    creature = add()
    bpy.ops.creeper.load_run(filepath=run_dir)
    creature.creeper.workers = 1
    assert bpy.ops.creeper.evolve() == {'FINISHED'}
    s = creature.creeper
    assert s.status == 'DONE' and s.loaded_from == "" and s.run_dir
    made_here = json.loads(s.history)["fitness"]
    assert made_here == read(os.path.join(run_dir, "history.json"))["fitness"]


def test_a_folder_being_written_loads_as_of_its_last_complete_generation(run_dir, tmp_path):
    """A run still going on: its best.json and history.json are written before its checkpoint,
    so a reader can find them a generation ahead of it."""
    ahead = tmp_path / "ahead"
    shutil.copytree(run_dir, ahead)
    checkpoint = (ahead / "checkpoint.json").read_text()
    engine("evolve", BIPED, "--out", ahead, "--resume", "--generations", 4)
    (ahead / "checkpoint.json").write_text(checkpoint)     # killed before its checkpoint
    assert len(read(ahead / "history.json")["fitness"]) == 4

    creature = add()
    assert bpy.ops.creeper.load_run(filepath=str(ahead)) == {'FINISHED'}
    s = creature.creeper
    assert s.generation == 3 and len(json.loads(s.history)["fitness"]) == 3
    assert json.loads(s.best_genome) == read(os.path.join(run_dir, "best.json"))


def test_a_renamed_creature_loads_its_run(run_dir):
    creature = add()
    creature.name = creature.creeper.model_name = "Hero"
    assert bpy.ops.creeper.load_run(filepath=run_dir) == {'FINISHED'}
    assert creature.creeper.status == 'LOADED'


@pytest.mark.parametrize("which", ["folder", "best.json"])
def test_a_run_of_another_creature_is_refused_and_changes_nothing(run_dir, mesh_state, which):
    creature = add("quadruped")
    before = mesh_state(creature)
    path = run_dir if which == "folder" else os.path.join(run_dir, "best.json")
    with pytest.raises(RuntimeError, match=r"quadruped: cannot load the run: .*evolved for model "
                                           r"'biped' \(7 vertices, 13 edges, 6 muscles\), not "
                                           r"for 'quadruped'"):
        bpy.ops.creeper.load_run(filepath=path)
    assert mesh_state(creature) == before


def test_a_moved_vertex_is_refused(run_dir, mesh_state):
    creature = add()
    creature.data.vertices[0].co.x += 0.01
    before = mesh_state(creature)
    with pytest.raises(RuntimeError, match="differs in its name, shape or settings"):
        bpy.ops.creeper.load_run(filepath=run_dir)
    assert mesh_state(creature) == before


def test_a_truncated_best_json_is_refused_and_the_loaded_gait_stays(run_dir, tmp_path,
                                                                    mesh_state):
    creature = add()
    bpy.ops.creeper.load_run(filepath=run_dir)
    before = mesh_state(creature)
    cut = tmp_path / "best.json"
    text = open(os.path.join(run_dir, "best.json")).read()
    cut.write_text(text[:len(text) // 2])
    with pytest.raises(RuntimeError, match=rf"cannot load the run: {cut}:1: not a valid genome "
                                           r"file .*truncated"):
        bpy.ops.creeper.load_run(filepath=str(cut))
    assert mesh_state(creature) == before


def test_a_folder_without_a_run_is_refused(tmp_path, mesh_state):
    creature = add()
    before = mesh_state(creature)
    with pytest.raises(RuntimeError, match="holds no Creeper run: it has no checkpoint.json"):
        bpy.ops.creeper.load_run(filepath=str(tmp_path))
    assert mesh_state(creature) == before


def test_the_loaded_gait_is_saved_with_the_blend(run_dir, tmp_path):
    creature = add()
    bpy.ops.creeper.load_run(filepath=run_dir)
    saved = {name: getattr(creature.creeper, name) for name in
             ("best_genome", "history", "status", "generation", "loaded_from", "population")}
    path = str(tmp_path / "loaded.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.read_homefile(app_template="", use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=path)
    creature = bpy.data.objects["biped"]
    assert {name: getattr(creature.creeper, name) for name in saved} == saved
    assert creature.creeper.graph is not None and creature.creeper.graph.packed_file is not None
    bpy.context.view_layer.objects.active = creature
    creature.creeper_bake.seconds = 1.0
    assert bpy.ops.creeper.bake() == {'FINISHED'}


def test_settings_the_panel_cannot_hold_load_with_a_warning(tmp_path, capfd):
    out = tmp_path / "two"
    engine("evolve", BIPED, "--out", out, "--population", 2, "--elites", 1, "--generations", 1,
           "--seconds", 0.5, "--workers", 1)
    creature = add()
    assert bpy.ops.creeper.load_run(filepath=str(out)) == {'FINISHED'}
    assert "the panel cannot hold the run's Population, so Evolve here would not repeat it" \
        in capfd.readouterr().out
    assert creature.creeper.status == 'LOADED' and creature.creeper.seconds == 0.5


def test_the_best_ever_of_the_creatures_own_run_loads_and_the_run_still_resumes(walker):
    creature = walker()
    for name, value in dict(population=6, generations=3, seconds=1.0, workers=1, seed=2).items():
        setattr(creature.creeper, name, value)
    assert bpy.ops.creeper.evolve() == {'FINISHED'}
    run_dir = creature.creeper.run_dir
    best_ever = os.path.join(run_dir, "best-ever.json")
    assert bpy.ops.creeper.load_run(filepath=best_ever) == {'FINISHED'}
    s = creature.creeper
    assert json.loads(s.best_genome) == read(best_ever)
    assert (s.status, s.run_dir, s.loaded_from) == ('LOADED', run_dir, best_ever)
    s.generations = 4
    assert bpy.ops.creeper.evolve(resume=True) == {'FINISHED'}
    assert (s.status, s.generation, s.loaded_from) == ('DONE', 4, "")
