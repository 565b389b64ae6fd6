"""A run read back for a model: its latest champion, its fitness history and its settings, from a
run folder or from a genome file (best.json). The one reader of a run folder's results, shared by
the add-on's Load Run and its live runs (docs/formats.md, "The run folder").

A run folder is read through its checkpoint, which `evolve` writes last and atomically after every
generation: a folder still being written is read as of its last complete generation, even when its
best.json or history.json are already a generation ahead of the checkpoint.

The model must be the one the run was evolved for, as Resume requires: the same points, lines,
masses and rigidities (the name alone may differ: a creature renamed since).
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from .evolve import CHECKPOINT_FILE, CheckpointError, Evolution, load_checkpoint
from .fileio import JsonFileError, read_json
from .genome import Genome, GenomeError, check_made_for, load_genome
from .runfiles import BEST_FILE
from .settings import EvolveSettings, SettingsError


class RunReadError(ValueError):
    """A path that holds no run that can be loaded for the model; str() names the file."""


@dataclasses.dataclass
class RunResults:
    source: str
    """The folder or file read."""
    genome: Genome
    """The champion to replay: the latest generation's, or the one of the genome file read."""
    settings: EvolveSettings
    """The run's settings."""
    history: dict | None
    """The history.json object of the run as of its checkpoint; None for a genome file without
    its run folder."""
    generations_done: int
    finished: bool
    """Whether the run has all its generations (or reached its target fitness)."""
    best_ever: Genome | None = None
    """The run's champion of highest fitness in any generation; None for a genome file without
    its run folder."""
    warnings: list = dataclasses.field(default_factory=list)

    @property
    def fitness(self) -> list[np.ndarray]:
        """Every generation's fitness, in population order ([] without a history)."""
        if self.history is None:
            return []
        return [np.asarray(g, dtype=np.float64) for g in self.history["fitness"]]


def read_run(path, model) -> RunResults:
    """A run folder or a genome file evolved for `model`; RunReadError says why not."""
    path = os.fspath(path)
    if os.path.isdir(path):
        results = folder_results(path, model)
        if results is None:
            raise RunReadError(f"{path}: its run has no generation done yet, so there is no gait "
                               "to load")
        return results
    if not os.path.exists(path):
        raise RunReadError(f"{path} does not exist")
    return _genome_file(path, model)


def folder_results(folder, model) -> RunResults | None:
    """The run in `folder` as of its checkpoint; None while it has no generation done. A folder
    without a checkpoint may still hold a lone best.json, which is read instead."""
    folder = os.fspath(folder)
    path = os.path.join(folder, CHECKPOINT_FILE)
    if not os.path.isfile(path):
        best = os.path.join(folder, BEST_FILE)
        if os.path.isfile(best):
            return _genome_file(best, model)
        raise RunReadError(f"{folder} holds no Creeper run: it has no {CHECKPOINT_FILE} (nor "
                           f"{BEST_FILE}); choose the folder `evolve --out` wrote, or a "
                           "best.json")
    run = _checkpoint(path, model)
    genome = run.best_genome()
    if genome is None:
        return None
    return RunResults(source=folder, genome=genome, settings=run.settings,
                      history=run.history_dict(), generations_done=run.generation,
                      finished=run.finished(), best_ever=run.best_ever_genome())


def _checkpoint(path: str, model) -> Evolution:
    """The checkpoint's run for `model`, which takes the run's name."""
    try:
        info = read_json(path, "checkpoint").get("model")
        if isinstance(info, dict) and isinstance(info.get("name"), str) and all(
                k in info for k in ("points", "lines", "muscles", "hash")):
            model = _named_as_run(info, model, "checkpoint")
    except JsonFileError as e:
        raise RunReadError(str(e)) from None
    except GenomeError as e:
        raise RunReadError(f"{path}: {e}") from None
    try:
        return load_checkpoint(path, model)
    except CheckpointError as e:
        raise RunReadError(str(e)) from None


def _named_as_run(info: dict, model, what: str):
    """`model` under the name of the run described by `info` (a genome's or checkpoint's
    "model"), if it is that run's model but for its name; else GenomeError naming the model by
    its own name."""
    renamed = dataclasses.replace(model, name=info["name"])
    try:
        check_made_for(info, renamed, what=what, strict=True)
    except GenomeError:
        check_made_for(info, model, what=what, strict=True)
        raise
    return renamed


def _genome_file(path: str, model) -> RunResults:
    """A genome file, with the history of the run folder it lies in when that folder's run is
    the genome's and has reached its generation."""
    try:
        genome = load_genome(path)
        _named_as_run(genome.model, model, "genome")
        settings = EvolveSettings.from_dict(genome.settings)
    except GenomeError as e:
        raise RunReadError(f"{path}: {e}" if not str(e).startswith(path) else str(e)) from None
    except SettingsError as e:
        raise RunReadError(f"{path}: {e}") from None
    folder = os.path.dirname(os.path.abspath(path))
    warnings = []
    if os.path.isfile(os.path.join(folder, CHECKPOINT_FILE)):
        try:
            run = folder_results(folder, model)
        except RunReadError as e:
            run = None
            warnings.append(f"warning: {e}; loading the genome without its run's history")
        if run is not None and _same_run(run, genome):
            return dataclasses.replace(run, source=path, genome=genome, warnings=warnings)
    done = genome.generation
    return RunResults(source=path, genome=genome, settings=settings, history=None,
                      generations_done=done, finished=done >= settings.generations,
                      warnings=warnings)


def _same_run(run: RunResults, genome: Genome) -> bool:
    """Whether `genome` is a champion of `run` as far as its checkpoint has come (a best.json a
    generation ahead of its checkpoint is not yet)."""
    def fixed(settings: dict) -> dict:
        return {k: v for k, v in settings.items() if k not in EvolveSettings.RESUMABLE}

    return (genome.model["hash"] == run.genome.model["hash"]
            and fixed(genome.settings) == fixed(run.settings.to_dict())
            and genome.generation <= run.generations_done)
