"""Evolution on a farm, from Blender: the add-on's preferences (never a .blend) choose the Python
that runs the engine and the Dask scheduler it sends generations to, the panel's run says where
they go, and Resume refuses a run folder that another process is writing, naming it."""

import importlib
import os
import stat
import sys
import time

import bpy
import pytest

pytest.importorskip("distributed")


@pytest.fixture
def preferences(installed):
    """The add-on's preferences, put back as a new user has them afterwards."""
    prefs = bpy.context.preferences.addons[installed].preferences
    yield prefs
    for name in ("evolution_python", "dask_scheduler", "dask_tls_ca", "dask_tls_cert",
                 "dask_tls_key"):
        setattr(prefs, name, "")
    bpy.context.preferences.system.use_online_access = False


@pytest.fixture
def runs(ext):
    return ext("operators.evolve_runs")


@pytest.fixture
def setup(ext):
    """Where runs go and with what they run, from the preferences."""
    return ext("operators.run_setup")


def tiny(obj, generations=2):
    for name, value in dict(population=6, generations=generations, seconds=1.0, workers=1,
                            seed=3).items():
        setattr(obj.creeper, name, value)
    return obj


def drawn_model(obj):
    package = type(obj.creeper).__module__.split(".properties.")[0]
    return importlib.import_module(f"{package}.operators.mesh_model").model_from_object(obj)[0]


def pump_to_end(runs, run, seconds=120.0):
    deadline = time.monotonic() + seconds
    while runs.pump(run, timeout=0.5):
        assert time.monotonic() < deadline


def test_evolve_runs_the_preferred_python_on_the_preferred_cluster(walker, runs, setup,
                                                                   preferences, tmp_path):
    # A studio's interpreter: here one that notes it ran, then is this Python.
    ran = tmp_path / "ran"
    studio = tmp_path / "studio-python"
    studio.write_text(f"#!/bin/sh\ntouch '{ran}'\nexec '{sys.executable}' \"$@\"\n")
    studio.chmod(studio.stat().st_mode | stat.S_IXUSR)
    preferences.evolution_python = str(studio)
    preferences.dask_scheduler = "local:1"
    obj = tiny(walker())
    run = runs.start_run(obj, drawn_model(obj), setup.new_run_dir(obj))
    assert run.destination == "a local Dask cluster of 1 worker processes"
    assert not run.remote and run.evaluation == ""
    seen = []
    deadline = time.monotonic() + 120
    while runs.pump(run, timeout=0.5):
        seen.append(run.evaluation)
        assert time.monotonic() < deadline
    assert "a local Dask cluster of 1 worker processes" in seen
    assert obj.creeper.status == 'DONE', obj.creeper.message
    assert obj.creeper.generation == 2
    assert ran.exists(), "the preferred interpreter ran the engine"


def test_a_scheduler_address_goes_to_the_engine_only_with_online_access(walker, setup,
                                                                         preferences):
    obj = tiny(walker())
    assert "--dask" not in setup.evolve_args("m.txt", "run", obj.creeper, False,
                                             setup.Evaluation())
    preferences.dask_scheduler = "tcp://127.0.0.1:8786"
    bpy.context.preferences.system.use_online_access = False
    folders = set(os.listdir(setup.runs_root()))
    with pytest.raises(RuntimeError, match="online access is off .* the Dask scheduler "
                                           "tcp://127.0.0.1:8786 is not used"):
        bpy.ops.creeper.evolve()
    assert set(os.listdir(setup.runs_root())) == folders, "a refused run makes no folder"
    bpy.context.preferences.system.use_online_access = True
    evaluation = setup.Evaluation()
    assert evaluation.remote and evaluation.destination == ("the Dask scheduler at "
                                                            "tcp://127.0.0.1:8786")
    args = setup.evolve_args("m.txt", "run", obj.creeper, False, evaluation)
    assert args[-2:] == ["--dask", "tcp://127.0.0.1:8786"]
    preferences.dask_scheduler = "tls://farm:8786"
    with pytest.raises(RuntimeError, match="a tls:// scheduler needs --dask-tls-ca"):
        bpy.ops.creeper.evolve()


def test_a_file_saved_with_a_scheduler_set_brings_none(walker, setup, preferences, tmp_path):
    tiny(walker())
    preferences.dask_scheduler = "local:2"
    blend = str(tmp_path / "farm.blend")
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    preferences.dask_scheduler = ""
    bpy.ops.wm.open_mainfile(filepath=blend)
    assert preferences.dask_scheduler == ""
    obj = bpy.data.objects["walker"]
    assert "--dask" not in setup.evolve_args("m.txt", "run", obj.creeper, False,
                                             setup.Evaluation())


def test_resume_refuses_a_run_folder_another_process_writes_naming_it(walker, ext):
    runlock = ext("creeper_addon.runlock")
    obj = tiny(walker())
    assert bpy.ops.creeper.evolve() == {'FINISHED'}
    obj.creeper.generations = 3
    lock = runlock.take(obj.creeper.run_dir)     # as a terminal's evolve --resume would
    try:
        with pytest.raises(RuntimeError, match=f"walker: cannot resume: .* is being written by "
                                               f"pid {os.getpid()} on host "):
            bpy.ops.creeper.evolve(resume=True)
    finally:
        lock.release()
    assert bpy.ops.creeper.evolve(resume=True) == {'FINISHED'}
    assert obj.creeper.generation == 3
