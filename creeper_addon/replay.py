"""The one way to build a replay of the paper's simulation mode (§5.1): "either a single neural
network with random initial weights is created, or a trained network is loaded from a file",
with the settings each one runs in."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .controller import DEFAULT_HIDDEN, Network, genome_length_for, network_for, random_genes
from .genome import Genome
from .physics import PhysicsParams
from .simulate import ControlParams
from .style import StyleParams
from .terrain import TerrainParams


@dataclass
class Replay:
    """A controller and the settings to run it in."""

    controller: Network
    physics: PhysicsParams
    control: ControlParams
    terrain_params: TerrainParams
    """of the random ("rough") terrain it evolved on."""
    energy_weight: float
    """w_e of eq. 14 its fitness is scored with."""
    fall_angle: float | None
    """degrees of the fall rule it is scored with (0 or None: none)."""
    warnings: list[str] = field(default_factory=list)
    """about the genome and the model it drives (see genome.check_made_for)."""
    style: StyleParams = field(default_factory=StyleParams)
    """the style terms its fitness is scored with (style.py)."""


def random_network(model, seed: int, hidden: int = DEFAULT_HIDDEN, n: int = 1) -> Network:
    """`n` random networks for `model` (every gene uniform), drawn from a generator seeded with
    `seed`: the same seed gives the same networks wherever they are made; symmetric over the
    model's pairs, as evolve's are by default."""
    rng = np.random.default_rng(seed)
    length = genome_length_for(model, hidden)
    return network_for(model, random_genes(rng, n, length), hidden)


def replay_for(model, genome: Genome | None = None, seed: int = 0,
               hidden: int | None = None) -> Replay:
    """The replay of `genome` (loaded for `model`) in the settings it was evolved with; without
    one, of a random network from `seed` with `hidden` neurons (default DEFAULT_HIDDEN) in the
    engine's default settings, no energy weight and no fall rule."""
    if genome is not None:
        return Replay(genome.controller(1), genome.physics, genome.control,
                      genome.terrain_params, genome.energy_weight, genome.fall_angle,
                      list(genome.warnings), genome.style)
    controller = random_network(model, seed, DEFAULT_HIDDEN if hidden is None else hidden)
    return Replay(controller, PhysicsParams(), ControlParams(), TerrainParams(), 0.0, None)
