"""`python -m creeper_addon validate|simulate|evolve|bench` (docs/formats.md, The command
line).

Each command is a module cmd_<name> with HELP, add_arguments(parser) and run(args) -> exit code
(see cli_common for the codes); COMMANDS lists them in the order --help shows them.
"""

from __future__ import annotations

import argparse
import signal
import sys

from . import cmd_bench, cmd_evolve, cmd_simulate, cmd_validate, gaitbench
from .cli_common import (EXIT_BAD_INPUT, EXIT_FAILED, EXIT_STOPPED, BadInput, Parser,
                         print_error_event, silence_stdout)

COMMANDS = {"validate": cmd_validate, "simulate": cmd_simulate, "evolve": cmd_evolve,
            "bench": cmd_bench}


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="python -m creeper_addon",
                    description="Creeper: evolve neural gaits for 2D creatures of points and lines.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True
    for name, command in COMMANDS.items():
        command.add_arguments(sub.add_parser(name, help=command.HELP))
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
            return gaitbench.main([a for a in argv[1:] if a != "--gait"])
        args = build_parser().parse_args(argv)
        return COMMANDS[args.command].run(args)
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
