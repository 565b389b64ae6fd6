"""`python -m creeper_addon validate MODEL`: check a model file and summarise it."""

from __future__ import annotations

import argparse

from .cli_common import EXIT_OK, load_model

HELP = "check a model file and summarise it"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", metavar="MODEL",
                        help="model text file (docs/formats.md, The model text format)")


def run(args) -> int:
    print(load_model(args.model).summary())
    return EXIT_OK
