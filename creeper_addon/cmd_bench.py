"""`python -m creeper_addon bench`: the simulation's throughput (bench.py); with --gait, whether
the bundled creatures learn to walk (gaitbench.py, which has options of its own)."""

from __future__ import annotations

import argparse
import json

from . import bench
from .backend import BACKENDS, BackendError, resolve
from .cli_common import EXIT_OK, BadInput

HELP = "throughput figures"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--gait", action="store_true",
                        help="evolve every bundled creature and tabulate how far it walks "
                        "(further options: bench --gait --help)")
    parser.add_argument("--backend", choices=BACKENDS, default="auto",
                        help="the backend to time; auto (default): every one that runs here, "
                        "side by side")


def run(args) -> int:
    try:
        backends = bench.backends_here() if args.backend == "auto" else [resolve(args.backend)]
    except BackendError as e:
        raise BadInput(str(e)) from None
    result = bench.run(backends=backends)
    print(json.dumps(result) if args.json else bench.format_result(result))
    return EXIT_OK
