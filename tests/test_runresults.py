"""Reading a run back (Load Run): a run folder as of its checkpoint, a genome file with or without
its folder's history, and the refusals of what was not evolved for the model."""

import dataclasses
import json
import os
import shutil

import numpy as np
import pytest

from creeper_addon import evolve as ev
from creeper_addon.genome import load_genome
from creeper_addon.model import parse_model
from creeper_addon.runresults import RunReadError, folder_results, read_run
from creeper_addon.settings import EvolveSettings

HOPPER = """name hopper
point 0 0
point 0.4 0
point 0.2 0.3
point 0.2 0.6 0.5
line 0 1
line 0 2
line 1 2
muscle 2 3
muscle 0 3 0.8
muscle 1 3
"""

def settings(**kw):
    return EvolveSettings(**{"population": 6, "generations": 3, "seconds": 0.5, "seed": 5,
                                "hidden": 4, "workers": 1, **kw})


@pytest.fixture(scope="module")
def hopper():
    return parse_model(HOPPER, "hopper.txt")[0]


@pytest.fixture(scope="module")
def run_dir(hopper, tmp_path_factory):
    out = str(tmp_path_factory.mktemp("runs") / "hopper")
    ev.evolve(ev.Evolution.start(hopper, settings()), out)
    return out


def read(path):
    with open(path) as f:
        return json.load(f)


def test_a_run_folder_gives_its_champion_history_and_settings(hopper, run_dir):
    results = read_run(run_dir, hopper)
    assert results.source == run_dir and not results.warnings
    assert results.genome.to_dict() == read(os.path.join(run_dir, "best.json"))
    assert results.history == read(os.path.join(run_dir, "history.json"))
    assert [len(f) for f in results.fitness] == [6, 6, 6]
    assert results.generations_done == 3 and results.finished
    assert results.settings.to_dict() == settings().to_dict()
    assert results.best_ever.to_dict() == read(os.path.join(run_dir, "best-ever.json"))


def test_a_folder_being_written_is_read_as_of_its_checkpoint(hopper, run_dir, tmp_path):
    """best.json and history.json are written before the checkpoint: a reader between those writes
    sees them a generation ahead, and must not mix that generation with the checkpoint's run."""
    ahead = str(tmp_path / "ahead")
    shutil.copytree(run_dir, ahead)
    run = ev.load_checkpoint(os.path.join(ahead, "checkpoint.json"), hopper)
    run.settings.generations = 4
    checkpoint = read(os.path.join(ahead, "checkpoint.json"))
    ev.evolve(run, ahead)
    with open(os.path.join(ahead, "checkpoint.json"), "w") as f:
        json.dump(checkpoint, f)      # as if killed before the checkpoint's write
    assert len(read(os.path.join(ahead, "history.json"))["fitness"]) == 4

    results = read_run(ahead, hopper)
    assert results.generations_done == 3 and len(results.fitness) == 3
    assert results.genome.to_dict() == read_run(run_dir, hopper).genome.to_dict()

    # best.json itself, a generation ahead: its own gait, without a history it is not part of yet.
    alone = read_run(os.path.join(ahead, "best.json"), hopper)
    assert alone.genome.generation == 4 and alone.history is None
    assert alone.generations_done == 4 and not alone.warnings


def test_best_json_in_its_folder_brings_the_runs_history(hopper, run_dir):
    results = read_run(os.path.join(run_dir, "best.json"), hopper)
    assert results.source == os.path.join(run_dir, "best.json")
    assert results.history == read_run(run_dir, hopper).history
    assert results.generations_done == 3


def test_a_genome_file_alone_is_its_gait_without_a_history(hopper, run_dir, tmp_path):
    path = tmp_path / "copied.json"
    shutil.copy(os.path.join(run_dir, "best.json"), path)
    results = read_run(path, hopper)
    assert results.history is None and results.fitness == []
    assert results.generations_done == results.genome.generation == 3
    assert results.finished
    assert np.array_equal(results.genome.genes, load_genome(path).genes)


def test_a_renamed_model_loads_its_run(hopper, run_dir):
    renamed = dataclasses.replace(hopper, name="Inchhopper")
    assert read_run(run_dir, renamed).genome.model["name"] == "hopper"
    assert read_run(os.path.join(run_dir, "best.json"), renamed).history is not None


def test_another_model_is_refused_naming_both(hopper, run_dir):
    other = parse_model(HOPPER.replace("name hopper", "name big")
                        .replace("point 0.2 0.6 0.5", "point 0.2 0.6 0.5\npoint 0.5 0.5")
                        .replace("line 1 2", "line 1 2\nline 3 4"), "big.txt")[0]
    for path in (run_dir, os.path.join(run_dir, "best.json")):
        with pytest.raises(RunReadError, match=r"evolved for model 'hopper' \(4 points, 6 lines, "
                                               r"3 muscles\), not for 'big' \(5 points"):
            read_run(path, other)


def test_a_moved_point_is_refused_as_resume_refuses_it(hopper, run_dir):
    moved = parse_model(HOPPER.replace("point 0.2 0.3", "point 0.2 0.31"), "hopper.txt")[0]
    for path in (run_dir, os.path.join(run_dir, "best.json")):
        with pytest.raises(RunReadError, match="differs in its name, shape or settings"):
            read_run(path, moved)


def test_a_truncated_genome_file_is_refused_with_its_line(hopper, run_dir, tmp_path):
    path = tmp_path / "best.json"
    text = open(os.path.join(run_dir, "best.json")).read()
    path.write_text(text[:len(text) // 2])
    with pytest.raises(RunReadError, match=rf"{path}:1: not a valid genome file .*truncated"):
        read_run(path, hopper)


def test_a_truncated_checkpoint_is_refused(hopper, run_dir, tmp_path):
    folder = tmp_path / "cut"
    shutil.copytree(run_dir, folder)
    text = (folder / "checkpoint.json").read_text()
    (folder / "checkpoint.json").write_text(text[:100])
    with pytest.raises(RunReadError, match="not a valid checkpoint file"):
        read_run(folder, hopper)
    # Its best.json still loads, alone, with a word on why its history does not come.
    results = read_run(folder / "best.json", hopper)
    assert results.history is None
    assert results.warnings and "not a valid checkpoint file" in results.warnings[0]


def test_a_folder_without_a_run_and_a_missing_path_are_refused(hopper, tmp_path):
    with pytest.raises(RunReadError, match="holds no Creeper run: it has no checkpoint.json"):
        read_run(tmp_path, hopper)
    with pytest.raises(RunReadError, match="does not exist"):
        read_run(tmp_path / "nothing.json", hopper)


def test_a_run_without_a_generation_done_has_nothing_to_load(hopper, tmp_path):
    out = str(tmp_path / "zero")
    ev.evolve(ev.Evolution.start(hopper, settings(generations=0)), out)
    assert folder_results(out, hopper) is None
    with pytest.raises(RunReadError, match="no generation done yet"):
        read_run(out, hopper)
