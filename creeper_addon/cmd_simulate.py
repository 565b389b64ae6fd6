"""`python -m creeper_addon simulate MODEL`: the paper's simulation mode (§5.1), one network
(random from --seed, or evolved: --genome) run with no learning, its trajectory written as
TRAJ.json (docs/formats.md, TRAJ.json)."""

from __future__ import annotations

import argparse
import functools
import sys

from . import backend
from .cli_common import EXIT_OK, BadInput, check_writable, finite, load_model, whole
from .controller import DEFAULT_HIDDEN
from .fileio import write_json_atomic
from .genome import GenomeError, load_genome
from .physics import PhysicsParams
from .replay import replay_for
from .settings import MAX_HIDDEN, MAX_SECONDS
from .simulate import simulate_trajectory
from .terrain import (TERRAIN_KINDS, TerrainError, check_under, random_terrain,
                      terrain_from_spec)

HELP = "the paper's simulation mode: run one network, no learning"
MAX_FRAMES = 1_000_000
"""Frames a simulate may record (--seconds × --fps): a trajectory file beyond is no use."""
_DEFAULT_PHYSICS = PhysicsParams()
DEFAULT_SECONDS = 10.0
"""Seconds of a random network's replay (a genome's is its trial's)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", metavar="MODEL",
                        help="model text file (docs/formats.md, The model text format)")
    parser.add_argument("--genome", metavar="FILE", help="best.json from evolve, replayed in "
                        "the settings it was evolved with, by default on its own trial (its "
                        "seconds and terrain); default: a random network from --seed")
    parser.add_argument("--seconds", type=finite("seconds", 0, True, MAX_SECONDS),
                        help=f"simulated seconds to run (default {DEFAULT_SECONDS:g}, or the "
                        "genome's trial length)")
    parser.add_argument("--fps", type=finite("fps", 0, True, 1000.0), default=30.0,
                        help="frames per simulated second recorded (default %(default)g)")
    parser.add_argument("--seed", type=whole("seed", 0, 2 ** 63 - 1),
                        help="seed of the random network and of the rough terrain (default 0)")
    parser.add_argument("--terrain", metavar="flat|rough|FILE",
                        help=f"{TERRAIN_KINDS} (default flat, or the genome's trial terrain)")
    parser.add_argument("--gravity", type=finite("gravity", 0),
                        help=f"m/s² (default {_DEFAULT_PHYSICS.gravity:g}, or the genome's)")
    parser.add_argument("--drag", type=finite("drag", 0),
                        help=f"1/s, 0 = off (default {_DEFAULT_PHYSICS.drag:g}, or the genome's)")
    parser.add_argument("--self-collision", action="store_true", default=None,
                        help="also collide points with the body's own lines (default off, or "
                        "the genome's)")
    parser.add_argument("--hidden", type=whole("hidden", 1, MAX_HIDDEN),
                        help=f"hidden neurons of a random network (default {DEFAULT_HIDDEN})")
    parser.add_argument("--out", metavar="TRAJ.json",
                        help="write the trajectory here (default: only print a summary)")
    backend.add_argument(parser)


def run(args) -> int:
    if args.out is not None:
        check_writable(args.out, "trajectory")
    model = load_model(args.model)
    genome = None
    if args.genome:
        try:
            genome = load_genome(args.genome, model)
        except GenomeError as e:
            raise BadInput(str(e)) from None
    replay = replay_for(model, genome, args.seed or 0, args.hidden)
    for warning in replay.warnings + _unused_flags(args, genome):
        print(warning, file=sys.stderr)
    seconds = args.seconds if args.seconds is not None else (
        float(genome.settings.get("seconds", DEFAULT_SECONDS)) if genome else DEFAULT_SECONDS)
    if seconds * args.fps > MAX_FRAMES:
        raise BadInput(f"--seconds {seconds:g} at --fps {args.fps:g} is "
                       f"{seconds * args.fps:,.0f} frames; at most {MAX_FRAMES:,}")
    overrides = {k: v for k, v in (("gravity", args.gravity), ("drag", args.drag),
                                   ("self_collision", args.self_collision)) if v is not None}
    own_trial = genome is not None and args.terrain is None
    try:
        physics = PhysicsParams.from_dict({**replay.physics.to_dict(), **overrides})
        if own_trial:
            # The terrain its fitness was scored on; a genome that does not name it walks the
            # random terrain its run's trials were drawn from, of --seed.
            seed = genome.terrain_seed if genome.terrain_seed is not None else args.seed or 0
            terrain = random_terrain(replay.terrain_params, seed)
        else:
            terrain = terrain_from_spec(args.terrain or "flat", args.seed or 0,
                                        replay.terrain_params, model)
        check_under(terrain, model)
    except (TerrainError, ValueError) as e:
        raise BadInput(str(e)) from None
    if round(seconds / physics.dt) < 1:
        raise BadInput(f"--seconds {seconds:g} is shorter than one time step "
                       f"({physics.dt:.3g} s)")
    try:
        backend.resolve(args.backend)
    except backend.BackendError as e:
        raise BadInput(str(e)) from None
    backend.warm_up(args.backend, lambda about_s: print(backend.compiling_message(about_s),
                                                        file=sys.stderr, flush=True))
    traj = simulate_trajectory(model, replay.controller, terrain, seconds, args.fps, physics,
                               replay.control, replay.fall_angle, replay.energy_weight,
                               replay.style,
                               run=functools.partial(backend.rollout, backend=args.backend))
    if args.out:
        try:
            write_json_atomic(args.out, traj)
        except OSError as e:
            raise BadInput(f"{args.out}: cannot write trajectory: {e.strerror or e}") from None
    # Evolution's own score, when this is the very trial it scored (its terrain, length, physics).
    exact = (own_trial and genome.terrain_seed is not None and not overrides
             and seconds == float(genome.settings.get("seconds", DEFAULT_SECONDS)))
    scored = genome.fitness if exact else None
    print(f"{model.name}: {len(traj['frames'])} frames at {args.fps:g} fps, centre of mass moved "
          f"{traj['distance']:+.3f} m in {seconds:g} s" + _score(traj, scored)
          + (f"; wrote {args.out}" if args.out else ""))
    return EXIT_OK


def _score(traj: dict, scored: float | None) -> str:
    """The summary's fitness and fall, for a genome's replay (a random network has neither)."""
    if traj["fitness"] is None:
        return ""
    text = f"; fitness {traj['fitness']:.3f}"
    if traj["fell"]:
        text += f", fell after {traj['fell_at']:.2f} s"
    elif traj["fell"] is False:
        text += ", did not fall"
    if scored is not None:
        text += f" (evolution scored it {scored:.3f} on this trial)"
    return text


def _unused_flags(args, genome) -> list[str]:
    """Lines for stderr about flags a genome makes moot."""
    if genome is None:
        return []
    notes = []
    if args.hidden is not None and args.hidden != genome.hidden:
        notes.append(f"note: --hidden {args.hidden} is not used: the genome brings its own "
                     f"network, of {genome.hidden} hidden neurons")
    if args.seed is not None and args.terrain is None and genome.terrain_seed is not None:
        notes.append(f"note: --seed {args.seed} is not used: the genome replays its own trial's "
                     f"terrain; add --terrain rough to walk the random terrain of seed "
                     f"{args.seed}")
    elif args.seed is not None and args.terrain not in (None, "rough"):
        notes.append(f"note: --seed {args.seed} is not used: the genome brings its own network, "
                     f"and --terrain {args.terrain} is not random")
    return notes
