"""Genomes: an evolved network and the genome file (its gene codes are in codes.py).

A genome file is JSON (never pickle):

    {"format": "creeper-genome", "version": 3,
     "model": {"name", "points", "lines", "muscles", "hash"},   # the model it was evolved for
     "hidden": H, "pairs": [[first, second], ...] (muscle numbers; [] = no symmetric controller),
     "genes": [codes], "fitness": f, "generation": g (from 1),
     "terrain_seed": its trial's terrain seed or null,
     "settings": {"physics": {...}, "control": {...}, "terrain": {...},
                  "energy_weight": w_e, "seconds": s, ...}}      # enough to replay the run

`evolve` writes it as DIR/best.json and DIR/best-ever.json; the add-on stores the same object in
the .blend.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field, replace

import numpy as np

from .codes import CODE_MAX
from .controller import Network, genome_length, input_count
from .fileio import JsonFileError, read_json, write_json_atomic
from .model import format_model
from .params import finite_number, whole_number, whole_numbers
from .settings import MAX_HIDDEN, EvolveSettings
from .simulate import ControlParams, PhysicsParams
from .style import StyleParams
from .terrain import TerrainParams

FORMAT = "creeper-genome"
VERSION = 3
"""Version 1 genomes clocked eq. 13 three times slower (see controller.CLOCK_SCALE); version 2 ones
were evolved while a line whose ends were both held on the ground could not pull either off it
(see physics.line_share). They would drive their creature differently now, so they are refused,
not misread."""


class GenomeError(ValueError):
    """A genome file or object that cannot drive the given model; str() says why."""


def model_hash(model) -> str:
    """Identity of a model's exact geometry and structure (its text form, name included)."""
    # surrogatepass: a name read from a genome's JSON may hold what no model file can.
    text = format_model(model).encode("utf-8", "surrogatepass")
    return "sha256:" + hashlib.sha256(text).hexdigest()


def model_info(model) -> dict:
    return {"name": model.name, **model.fingerprint(), "hash": model_hash(model)}


def _describe(info: dict) -> str:
    return (f"'{info['name']}' ({info['points']} points, {info['lines']} lines, "
            f"{info['muscles']} muscles)")


def check_made_for(info: dict, model, what: str = "genome", strict: bool = False) -> list[str]:
    """Check that `model` is the one a genome or checkpoint was made for (`info`): its warnings,
    or GenomeError.

    Different counts mean a network of another shape: always an error. Same counts but different
    geometry: an error when `strict` (a resumed run must be the same run), else a warning; a new
    name alone is no difference then.
    """
    mine = model_info(model)
    if info["hash"] == mine["hash"]:
        return []
    if not strict and model_hash(replace(model, name=info["name"])) == info["hash"]:
        return []       # the same creature, renamed
    counts = ("points", "lines", "muscles")
    same_counts = all(info[k] == mine[k] for k in counts)
    if strict or not same_counts:
        raise GenomeError(f"this {what} was evolved for model {_describe(info)}, "
                          f"not for {_describe(mine)}"
                          + (", which differs in its name, shape or settings" if same_counts
                             else ""))
    return [f"warning: this {what} was evolved for model {_describe(info)}; '{mine['name']}' has "
            "the same numbers of points, lines and muscles but differs in shape or settings, "
            "so the gait may not replay as evolved"]


@dataclass(eq=False)
class Genome:
    """One evolved (or random) network and everything needed to replay it."""

    model: dict
    hidden: int
    genes: np.ndarray
    fitness: float | None = None
    generation: int = 0
    """The generation it was the champion of, counted from 1 as the console counts them (0: of
    none, or a file written before generations were counted so)."""
    settings: dict = field(default_factory=dict)
    terrain_seed: int | None = None
    """The seed of the random terrain its fitness was scored on in its generation: its own
    trial, which `simulate --genome` replays. None if unknown."""
    warnings: list = field(default_factory=list, compare=False)
    pairs: tuple = ()
    """(first, second) muscle numbers whose outputs share genes (controller.Network); () when
    the run ignored the model's pairs, or it had none. A replay builds the same controller."""

    @property
    def n_inputs(self) -> int:
        return input_count(self.model["points"], self.model["muscles"])

    @property
    def n_outputs(self) -> int:
        return self.model["muscles"]

    def controller(self, n: int = 1):
        """A Network running this genome for a batch of `n` identical individuals."""
        return Network(np.tile(self.genes, (n, 1)), self.n_inputs, self.hidden, self.n_outputs,
                       self.pairs)

    @property
    def physics(self):
        return PhysicsParams.from_dict(self.settings.get("physics", {}))

    @property
    def control(self):
        return ControlParams.from_dict(self.settings.get("control", {}))

    @property
    def terrain_params(self):
        return TerrainParams.from_dict(self.settings.get("terrain", {}))

    @property
    def style(self):
        return StyleParams.from_dict(self.settings.get("style", {}))

    @property
    def energy_weight(self) -> float:
        return float(self.settings.get("energy_weight", 0.0))

    @property
    def fall_angle(self) -> float:
        """Degrees (0: no fall rule), as the run that evolved it scored its trials."""
        return float(self.settings.get("fall_angle", 0.0))

    def to_dict(self) -> dict:
        return {"format": FORMAT, "version": VERSION, "model": dict(self.model),
                "hidden": self.hidden, "pairs": [list(pair) for pair in self.pairs],
                "genes": self.genes.tolist(),
                "fitness": self.fitness, "generation": self.generation,
                "terrain_seed": self.terrain_seed, "settings": self.settings}


def make_genome(model, genes, hidden: int, fitness=None, generation: int = 0,
                settings: dict | None = None, terrain_seed: int | None = None,
                paired: bool = True) -> Genome:
    """The genome of `genes` for `model`, symmetric over its pairs unless not `paired`."""
    genes = np.asarray(genes, dtype=np.uint16).reshape(-1)
    pairs = tuple(model.muscle_pairs) if paired else ()
    expected = genome_length(input_count(model.n_points, model.n_muscles), hidden,
                             model.n_muscles, len(pairs))
    if len(genes) != expected:
        raise GenomeError(f"{len(genes)} genes given, the network needs {expected}")
    return Genome(model=model_info(model), hidden=int(hidden), genes=genes, pairs=pairs,
                  fitness=None if fitness is None else float(fitness),
                  generation=int(generation), settings=dict(settings or {}),
                  terrain_seed=None if terrain_seed is None else int(terrain_seed))


def _need(cond, where, message):
    if not cond:
        raise GenomeError(f"{where}: {message}")


def genes_from_list(values, where: str, expected: int | None = None,
                    network: str = "the network") -> np.ndarray:
    """Validate a JSON list of 16-bit codes (shared with checkpoints); `network` names what
    needs `expected` of them."""
    _need(isinstance(values, list), where, "genes must be a list of whole numbers")
    if expected is not None:
        _need(len(values) == expected, where,
              f"{len(values)} genes, but {network} needs {expected} (truncated or edited?)")
    codes = whole_numbers(values, 0, CODE_MAX)
    if codes is None:
        bad = next(i for i, v in enumerate(values) if not (whole_number(v) and 0 <= v <= CODE_MAX))
        raise GenomeError(f"{where}: gene {bad} is {values[bad]!r}, not a code from 0 to {CODE_MAX}")
    return codes.astype(np.uint16)


def genome_from_dict(d, model=None, where: str = "genome") -> Genome:
    """Validate a genome object (as read from JSON); with `model`, check that it fits."""
    _need(isinstance(d, dict) and d.get("format") == FORMAT, where,
          f"not a Creeper genome (expected \"format\": \"{FORMAT}\")")
    _need(d.get("version") == VERSION, where,
          f"genome version {d.get('version')!r} is not supported (this Creeper reads {VERSION}; "
          "a gait evolved by another version would move differently: evolve it again)")
    info = d.get("model")
    _need(isinstance(info, dict), where, "\"model\" must be an object")
    _need(isinstance(info.get("name"), str) and isinstance(info.get("hash"), str), where,
          "\"model\" needs a name and a hash")
    for k in ("points", "lines", "muscles"):
        _need(whole_number(info.get(k)) and info[k] >= 0, where, f"model.{k} must be a whole number")
    hidden = d.get("hidden")
    _need(whole_number(hidden) and 1 <= hidden <= MAX_HIDDEN, where,
          f"\"hidden\" must be a whole number from 1 to {MAX_HIDDEN}")
    fitness = d.get("fitness")
    _need(fitness is None or finite_number(fitness), where, "\"fitness\" must be a number")
    generation = d.get("generation", 0)
    _need(whole_number(generation) and generation >= 0, where,
          "\"generation\" must be a whole number")
    terrain_seed = d.get("terrain_seed")
    _need(terrain_seed is None or whole_number(terrain_seed) and 0 <= terrain_seed < 1 << 64,
          where, "\"terrain_seed\" must be a whole number from 0 to 2^64 - 1, or null")
    settings = d.get("settings", {})
    _need(isinstance(settings, dict), where, "\"settings\" must be an object")
    _check_settings(settings, where)
    pairs = _pairs_from_list(d.get("pairs", []), info["muscles"], where)
    expected = genome_length(input_count(info["points"], info["muscles"]), hidden,
                             info["muscles"], len(pairs))
    paired = f" ({len(pairs)} pairs sharing genes)" if pairs else ""
    genes = genes_from_list(d.get("genes"), where, expected,
                            f"a network of {hidden} hidden neurons for its model's "
                            f"{info['points']} points and {info['muscles']} muscles{paired}")
    genome = Genome(model={k: info[k] for k in ("name", "points", "lines", "muscles", "hash")},
                    hidden=hidden, genes=genes,
                    fitness=None if fitness is None else float(fitness),
                    generation=generation, settings=settings, terrain_seed=terrain_seed,
                    pairs=pairs)
    if model is not None:
        try:
            genome.warnings = check_made_for(genome.model, model)
        except GenomeError as e:
            raise GenomeError(f"{where}: {e}") from None
    return genome


def _pairs_from_list(values, n_muscles: int, where: str) -> tuple:
    """A genome's "pairs": [first, second] muscle numbers, every muscle in one pair at most
    (files from before symmetric controllers have none)."""
    _need(isinstance(values, list) and all(isinstance(p, list) and len(p) == 2 for p in values),
          where, "\"pairs\" must be a list of [first, second] muscle numbers")
    muscles = [m for pair in values for m in pair]
    _need(all(whole_number(m) and 0 <= m < n_muscles for m in muscles)
          and len(set(muscles)) == len(muscles), where,
          f"\"pairs\" must join different muscles of 0 to {n_muscles - 1}, each in one pair "
          "at most")
    return tuple((int(p), int(q)) for p, q in values)


def _check_settings(settings: dict, where: str) -> None:
    """The settings a replay uses, checked as `evolve` checks a checkpoint's."""
    try:
        EvolveSettings.from_dict(settings)
    except ValueError as e:
        raise GenomeError(f"{where}: {e}") from None


def load_genome(path, model=None) -> Genome:
    try:
        d = read_json(path, "genome")
    except JsonFileError as e:
        raise GenomeError(str(e)) from None
    return genome_from_dict(d, model, where=os.fspath(path))


def save_genome(genome: Genome, path) -> None:
    write_json_atomic(path, genome.to_dict())
