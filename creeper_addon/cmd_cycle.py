"""`python -m creeper_addon cycle MODEL --genome best.json`: the walk cycle of an evolved gait
(issue 16): one stride, or --strides N, re-run on flat ground, that loops without a hitch, the body
in place and the forward travel as a root track, written as CYCLE.json (docs/formats.md, Walk
cycle). A gait with no repeating stride is refused with a one-line message (exit 2)."""

from __future__ import annotations

import argparse
import sys

from .cli_common import EXIT_OK, BadInput, check_writable, finite, load_model, whole
from .cycle import DEFAULT_FPS, DEFAULT_SECONDS, DEFAULT_WARMUP_S, CycleError, walk_cycle
from .fileio import write_json_atomic
from .genome import GenomeError, load_genome
from .settings import MAX_SECONDS

HELP = "cut a looping walk cycle (root motion apart) from a genome"
MAX_STRIDES = 100


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", metavar="MODEL", help="model text file (docs/formats.md, Model)")
    parser.add_argument("--genome", metavar="FILE", required=True,
                        help="best.json from evolve, run in the settings it was evolved with")
    parser.add_argument("--strides", type=whole("strides", 1, MAX_STRIDES), default=1,
                        help="strides per cycle (default %(default)s; a gait that alternates "
                        "its feet may need 2)")
    parser.add_argument("--warmup", type=finite("warm-up", 0, False, MAX_SECONDS),
                        default=DEFAULT_WARMUP_S,
                        help="simulated seconds dropped before the recording (default "
                        "%(default)g)")
    parser.add_argument("--seconds", type=finite("seconds", 0, True, MAX_SECONDS),
                        help=f"simulated seconds recorded after the warm-up, to find the best "
                        "stride in (default: the rest of the genome's trial, "
                        f"{DEFAULT_SECONDS:g} of the default 30 s)")
    parser.add_argument("--fps", type=finite("fps", 0, True, 1000.0), default=DEFAULT_FPS,
                        help="frames per second of the cycle (default %(default)g)")
    parser.add_argument("--out", metavar="CYCLE.json",
                        help="write the cycle here (default: only print a summary)")


def run(args) -> int:
    if args.out is not None:
        check_writable(args.out, "cycle")
    model = load_model(args.model)
    try:
        genome = load_genome(args.genome, model)
    except GenomeError as e:
        raise BadInput(str(e)) from None
    for warning in genome.warnings:
        print(warning, file=sys.stderr)
    try:
        cycle = walk_cycle(model, genome, args.strides, args.warmup, args.seconds, args.fps)
    except CycleError as e:
        raise BadInput(f"{args.genome}: no walk cycle: {e}") from None
    if args.out:
        try:
            write_json_atomic(args.out, cycle.to_dict())
        except OSError as e:
            raise BadInput(f"{args.out}: cannot write cycle: {e.strerror or e}") from None
    print(cycle.summary() + (f"; wrote {args.out}" if args.out else ""))
    warning = cycle.warning()
    if warning:
        print(warning, file=sys.stderr)
    return EXIT_OK
