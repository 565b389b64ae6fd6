"""The parts every command of `python -m creeper_addon` shares (docs/formats.md, The command
line): the exit codes, the parser, the argument types and the one-line error messages.

The exit codes (exit_codes.py) are EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT and EXIT_STOPPED.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

from .exit_codes import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, EXIT_STOPPED
from .fileio import atomic_target
from .model import ModelError, read_model

__all__ = ["EXIT_BAD_INPUT", "EXIT_FAILED", "EXIT_OK", "EXIT_STOPPED", "BadInput", "Parser",
           "check_writable", "finite", "format_clock", "load_model", "print_error_event",
           "silence_stdout", "whole"]


class BadInput(Exception):
    """A problem with what the user gave us; str() is the whole message."""


class Parser(argparse.ArgumentParser):
    """The commands' parser: whole option names only, and an error is BadInput (one line)."""

    def __init__(self, *args, **kwargs):
        # Whole option names only: a program reading evolve's output checks for "--json".
        super().__init__(*args, allow_abbrev=False, **kwargs)

    def error(self, message):
        raise BadInput(f"{self.prog}: {message} (--help lists the options)")


def finite(kind, low=None, low_open=False, high=math.inf):
    """An argument type: a finite number >= low (> low if low_open) and <= high."""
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


def whole(kind, low, high):
    """An argument type: a whole number from low to high."""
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


def load_model(path):
    """The model in the file at `path`, its warnings printed on stderr; BadInput if it has none."""
    try:
        model, warnings = read_model(path)
    except ModelError as e:
        raise BadInput(str(e)) from None
    for w in warnings:
        print(w, file=sys.stderr)
    return model


def check_writable(path, what: str) -> None:
    """BadInput now, rather than after the work, for an --out file that cannot be written;
    `what` names its content ("trajectory")."""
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
        raise BadInput(f"--out {path!r}: cannot write {what}: {problem}")


def format_clock(seconds: float) -> str:
    """A duration as m:ss, or h:mm:ss from an hour."""
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    return f"{h}:{rest // 60:02d}:{rest % 60:02d}" if h else f"{rest // 60}:{rest % 60:02d}"
