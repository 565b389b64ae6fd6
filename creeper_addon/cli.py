"""`python -m creeper_addon validate|simulate|evolve|bench` (DESIGN.md §4).

Exit codes: 0 done, 1 failed (out of memory, say), 2 bad input (a one-line message on stderr, never
a traceback), 130 stopped.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys

import numpy as np

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_STOPPED = 0, 1, 2, 130


class BadInput(Exception):
    """A problem with what the user gave us; str() is the whole message."""


class Parser(argparse.ArgumentParser):
    """The commands' parser: whole option names only, and an error is BadInput (one line)."""

    def __init__(self, *args, **kwargs):
        # Whole option names only: a program reading evolve's output checks for "--json".
        super().__init__(*args, allow_abbrev=False, **kwargs)

    def error(self, message):
        raise BadInput(f"{self.prog}: {message} (--help lists the options)")


def _finite(kind, low=None, low_open=False, high=math.inf):
    def convert(text):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not math.isfinite(value) or value > high or (low is not None and (
                value <= low if low_open else value < low)):
            bound = f"{'>' if low_open else '>='} {low:g}" if low is not None else "finite"
            bound += f" and <= {high:g}" if high < math.inf else ""
            raise argparse.ArgumentTypeError(f"{kind} must be a number {bound}, not {text!r}")
        return value
    return convert


def _whole(kind, low, high):
    def convert(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"{kind} must be a whole number from {low} to "
                                             f"{high}, not {text!r}")
        return value
    return convert


MAX_FRAMES = 1_000_000
"""Frames a simulate may record (--seconds × --fps): a trajectory file beyond is no use."""


def build_parser() -> argparse.ArgumentParser:
    from . import evolve
    from .genome import MAX_HIDDEN
    parser = Parser(prog="python -m creeper_addon",
                     description="Creeper: evolve neural gaits for 2D creatures of points and lines.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True

    p = sub.add_parser("validate", help="check a model file and summarise it")
    p.add_argument("model", metavar="MODEL")

    p = sub.add_parser("simulate", help="the paper's simulation mode: run one network, no learning")
    p.add_argument("model", metavar="MODEL")
    p.add_argument("--genome", metavar="FILE", help="best.json from evolve (default: a random "
                   "network from --seed)")
    p.add_argument("--seconds", type=_finite("seconds", 0, True, evolve.MAX_SECONDS),
                   default=10.0)
    p.add_argument("--fps", type=_finite("fps", 0, True, 1000.0), default=30.0)
    p.add_argument("--seed", type=_whole("seed", 0, 2 ** 63 - 1), default=0)
    p.add_argument("--terrain", default="flat", metavar="flat|rough|FILE")
    p.add_argument("--gravity", type=_finite("gravity", 0), help="m/s² (default 9.81)")
    p.add_argument("--drag", type=_finite("drag", 0), help="1/s (0 = off; default 0.1)")
    p.add_argument("--self-collision", action="store_true", default=None)
    p.add_argument("--hidden", type=_whole("hidden", 1, MAX_HIDDEN),
                   help="hidden neurons of a random network")
    p.add_argument("--out", metavar="TRAJ.json")

    p = sub.add_parser("evolve", help="the paper's training mode: evolve a gait")
    evolve.add_evolve_arguments(p)

    p = sub.add_parser("bench", help="throughput figures")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--gait", action="store_true",
                   help="evolve every bundled creature and tabulate how far it walks (further "
                   "options: bench --gait --help)")
    return parser


def _stop_on_sigterm(*_args):
    raise KeyboardInterrupt


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    # SIGTERM stops like Ctrl-C (exit 130); evolve installs its own, which writes a checkpoint.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _stop_on_sigterm)
    try:
        if argv[:1] == ["bench"] and "--gait" in argv:
            # The gait benchmark has options (and a --help) of its own.
            from . import gaitbench
            return gaitbench.main([a for a in argv[1:] if a != "--gait"])
        args = build_parser().parse_args(argv)
        return _COMMANDS[args.command](args)
    except BadInput as e:
        print(str(e), file=sys.stderr)
        if argv[:1] == ["evolve"] and "--json" in argv:
            print_error_event(str(e))   # a program reading the JSON lines learns why it never ran
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("stopped", file=sys.stderr)
        return EXIT_STOPPED
    except BrokenPipeError:
        silence_stdout()      # the reader of stdout went away (`| head`): stop, quietly
        return EXIT_STOPPED
    except MemoryError:
        print("error: out of memory (a smaller population, fewer seconds or frames may fit)",
              file=sys.stderr)
        return EXIT_FAILED


def silence_stdout() -> None:
    """Point stdout at the null device: Python's own flush of it at exit would fail again."""
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


def print_error_event(message: str) -> None:
    """evolve --json's `error` event, after the message went to stderr: if stdout's reader has
    gone, stderr has said it all."""
    try:
        print(json.dumps({"event": "error", "message": message}), flush=True)
    except BrokenPipeError:
        silence_stdout()


def _load_model(path):
    from .model import ModelError, read_model
    try:
        model, warnings = read_model(path)
    except ModelError as e:
        raise BadInput(str(e)) from None
    for w in warnings:
        print(w, file=sys.stderr)
    return model


def cmd_validate(args) -> int:
    model = _load_model(args.model)
    print(model.summary())
    return EXIT_OK


def cmd_simulate(args) -> int:
    from .controller import DEFAULT_HIDDEN, genome_length, n_inputs, network_for, random_genes
    from .fileio import write_json_atomic
    from .genome import GenomeError, load_genome
    from .physics import PhysicsParams
    from .simulate import ControlParams, simulate_trajectory
    from .terrain import TerrainError, TerrainParams, check_under, terrain_from_spec

    if args.seconds * args.fps > MAX_FRAMES:
        raise BadInput(f"--seconds {args.seconds:g} at --fps {args.fps:g} is "
                       f"{args.seconds * args.fps:,.0f} frames; at most {MAX_FRAMES:,}")
    if args.out is not None:
        _check_writable(args.out)
    model = _load_model(args.model)
    physics, control, terrain_params = PhysicsParams(), ControlParams(), TerrainParams()
    energy_weight, fall_angle = 0.0, None
    if args.genome:
        try:
            genome = load_genome(args.genome, model)
        except GenomeError as e:
            raise BadInput(str(e)) from None
        for warning in genome.warnings:
            print(warning, file=sys.stderr)
        controller = genome.controller(1)
        physics, control = genome.physics, genome.control
        terrain_params, energy_weight = genome.terrain_params, genome.energy_weight
        fall_angle = genome.fall_angle
    else:
        hidden = DEFAULT_HIDDEN if args.hidden is None else args.hidden
        rng = np.random.default_rng(args.seed)
        length = genome_length(n_inputs(model), hidden, model.n_muscles)
        controller = network_for(model, random_genes(rng, 1, length), hidden)
    overrides = {k: v for k, v in (("gravity", args.gravity), ("drag", args.drag),
                                   ("self_collision", args.self_collision)) if v is not None}
    try:
        physics = PhysicsParams.from_dict({**physics.to_dict(), **overrides})
        terrain = terrain_from_spec(args.terrain, args.seed, terrain_params, model)
        check_under(terrain, model)
    except (TerrainError, ValueError) as e:
        raise BadInput(str(e)) from None
    if round(args.seconds / physics.dt) < 1:
        raise BadInput(f"--seconds {args.seconds:g} is shorter than one time step "
                       f"({physics.dt:.3g} s)")
    traj = simulate_trajectory(model, controller, terrain, args.seconds, args.fps, physics, control,
                               fall_angle, energy_weight)
    if args.out:
        try:
            write_json_atomic(args.out, traj)
        except OSError as e:
            raise BadInput(f"{args.out}: cannot write trajectory: {e.strerror or e}") from None
    print(f"{model.name}: {len(traj['frames'])} frames at {args.fps:g} fps, centre of mass moved "
          f"{traj['distance']:+.3f} m in {args.seconds:g} s"
          + (f"; wrote {args.out}" if args.out else ""))
    return EXIT_OK


def _check_writable(path) -> None:
    """BadInput now, rather than after the simulation, for a TRAJ file that cannot be written."""
    from .fileio import atomic_target
    problem = ("the name is empty" if not path.strip() else
               "it is a folder" if os.path.isdir(path) else None)
    if problem is None:
        try:
            folder = os.path.dirname(atomic_target(path))
        except OSError as e:
            problem = e.strerror
        else:
            problem = (f"there is no folder {folder}" if not os.path.isdir(folder) else
                       f"the folder {folder} is not writable"
                       if not os.access(folder, os.W_OK) else None)
    if problem:
        raise BadInput(f"--out {path!r}: cannot write trajectory: {problem}")


def cmd_evolve(args) -> int:
    from . import evolve
    return evolve.run_evolve_command(args)


def cmd_bench(args) -> int:
    from . import bench
    result = bench.run()
    print(json.dumps(result) if args.json else bench.format_result(result))
    return EXIT_OK


_COMMANDS = {"validate": cmd_validate, "simulate": cmd_simulate, "evolve": cmd_evolve,
             "bench": cmd_bench}
