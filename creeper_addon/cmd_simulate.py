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
from .terrain import TERRAIN_KINDS, TerrainError, check_under, terrain_from_spec

HELP = "the paper's simulation mode: run one network, no learning"
MAX_FRAMES = 1_000_000
"""Frames a simulate may record (--seconds × --fps): a trajectory file beyond is no use."""
_DEFAULT_PHYSICS = PhysicsParams()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", metavar="MODEL",
                        help="model text file (docs/formats.md, The model text format)")
    parser.add_argument("--genome", metavar="FILE", help="best.json from evolve, run in the "
                        "settings it was evolved with (default: a random network from --seed)")
    parser.add_argument("--seconds", type=finite("seconds", 0, True, MAX_SECONDS), default=10.0,
                        help="simulated seconds to run (default %(default)g)")
    parser.add_argument("--fps", type=finite("fps", 0, True, 1000.0), default=30.0,
                        help="frames per simulated second recorded (default %(default)g)")
    parser.add_argument("--seed", type=whole("seed", 0, 2 ** 63 - 1), default=0,
                        help="seed of the random network and of the rough terrain "
                        "(default %(default)s)")
    parser.add_argument("--terrain", default="flat", metavar="flat|rough|FILE",
                        help=f"{TERRAIN_KINDS} (default %(default)s)")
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
    if args.seconds * args.fps > MAX_FRAMES:
        raise BadInput(f"--seconds {args.seconds:g} at --fps {args.fps:g} is "
                       f"{args.seconds * args.fps:,.0f} frames; at most {MAX_FRAMES:,}")
    if args.out is not None:
        check_writable(args.out, "trajectory")
    model = load_model(args.model)
    genome = None
    if args.genome:
        try:
            genome = load_genome(args.genome, model)
        except GenomeError as e:
            raise BadInput(str(e)) from None
    replay = replay_for(model, genome, args.seed, args.hidden)
    for warning in replay.warnings:
        print(warning, file=sys.stderr)
    overrides = {k: v for k, v in (("gravity", args.gravity), ("drag", args.drag),
                                   ("self_collision", args.self_collision)) if v is not None}
    try:
        physics = PhysicsParams.from_dict({**replay.physics.to_dict(), **overrides})
        terrain = terrain_from_spec(args.terrain, args.seed, replay.terrain_params, model)
        check_under(terrain, model)
    except (TerrainError, ValueError) as e:
        raise BadInput(str(e)) from None
    if round(args.seconds / physics.dt) < 1:
        raise BadInput(f"--seconds {args.seconds:g} is shorter than one time step "
                       f"({physics.dt:.3g} s)")
    try:
        backend.resolve(args.backend)
    except backend.BackendError as e:
        raise BadInput(str(e)) from None
    traj = simulate_trajectory(model, replay.controller, terrain, args.seconds, args.fps, physics,
                               replay.control, replay.fall_angle, replay.energy_weight,
                               run=functools.partial(backend.rollout, backend=args.backend))
    if args.out:
        try:
            write_json_atomic(args.out, traj)
        except OSError as e:
            raise BadInput(f"{args.out}: cannot write trajectory: {e.strerror or e}") from None
    print(f"{model.name}: {len(traj['frames'])} frames at {args.fps:g} fps, centre of mass moved "
          f"{traj['distance']:+.3f} m in {args.seconds:g} s"
          + (f"; wrote {args.out}" if args.out else ""))
    return EXIT_OK
