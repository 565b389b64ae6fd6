"""`python -m creeper_addon evolve`: the paper's training mode from the command line
(docs/formats.md, The command line), and the checks a program that starts it can make first
(settings_from_flags, check_resume)."""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import sys
import threading

from . import backend, dask_eval, runlock
from .cli_common import (EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, EXIT_STOPPED, format_clock,
                         print_error_event)
from .evaluation import WorkerError
from .evolve import (BEST_EVER_FILE, BEST_FILE, CHECKPOINT_FILE, CheckpointError, Evolution,
                     Stopped, StopSignal, check_ground, evolve, load_checkpoint)
from .genome import GenomeError
from .model import Model, ModelError, read_model
from .runlock import RunLocked
from .settings import FINAL_CANDIDATES, EvolveSettings, SettingsError
from .style import SPEED_UNITS
from .terrain import TerrainError

HELP = "the paper's training mode: evolve a gait"

_NEW = EvolveSettings()
"""A new run's settings, whose values the options' help gives as defaults."""
_OPTIONS = (
    # flag, settings field, type, help
    ("--population", "population", int, f"individuals per generation (default {_NEW.population})"),
    ("--generations", "generations", int, f"generations to run (default {_NEW.generations})"),
    ("--seconds", "seconds", float,
     f"simulated seconds per individual (default {_NEW.seconds:g})"),
    ("--seed", "seed", int, f"seed of the run (default {_NEW.seed})"),
    ("--hidden", "hidden", int, f"hidden neurons (default {_NEW.hidden})"),
    ("--energy-weight", "energy_weight", float,
     f"w_e of eq. 14 (default {_NEW.energy_weight:g})"),
    ("--fall-angle", "fall_angle", float,
     f"degrees a body may turn from its drawn pose before it has fallen and its trial stops "
     f"counting; so has one whose upper half rests on the ground for 1 s (default "
     f"{_NEW.fall_angle:g}; 0 = no fall rule)"),
    ("--mutation", "mu_mut", float, f"per-weight mutation probability (default {_NEW.mu_mut:g})"),
    ("--crossover", "mu_cross", float,
     f"per-weight crossover switch probability (default {_NEW.mu_cross:g})"),
    ("--elites", "elites", int, f"best individuals kept unchanged (default {_NEW.elites})"),
    ("--final-trials", "final_trials", int,
     f"after the last generation its {FINAL_CANDIDATES} fittest each walk this many fresh "
     f"terrains, the best there becomes the champion (default {_NEW.final_trials}; 0 = the "
     "fittest, as the paper)"),
    ("--target-fitness", "target_fitness", float,
     "stop once the best reaches this fitness (default: run every generation)"),
    ("--pairs", "pairs", bool, "drive the model's pairs of limbs (its pair lines) alike, half "
     "a stride apart, with shared genes; --no-pairs gives every muscle genes of its own "
     "(default: pairs)"),
)
_GROUP_OPTIONS = (
    # flag, settings group, field, type, help
    ("--bump-height", "terrain", "bump_height", float,
     f"metres, typical height of terrain bumps (default {_NEW.terrain.bump_height:g})"),
    ("--bump-length", "terrain", "bump_length", float,
     f"metres between terrain bumps (default {_NEW.terrain.bump_length:g})"),
    ("--roughness", "terrain", "roughness", float,
     f"0-1, share of small-scale terrain detail (default {_NEW.terrain.roughness:g})"),
    ("--slope", "terrain", "slope", float,
     f"degrees, overall incline, uphill positive (default {_NEW.terrain.slope:g})"),
    ("--gravity", "physics", "gravity", float,
     f"m/s², magnitude (default {_NEW.physics.gravity:g})"),
    ("--drag", "physics", "drag", float, f"1/s, 0 = off (default {_NEW.physics.drag:g})"),
    ("--self-collision", "physics", "self_collision", bool,
     "also collide points with the body's own lines (default off)"),
    ("--friction", "physics", "friction", float,
     "Coulomb coefficient μ >= 0 of the ground, or inf: the paper's sticky contacts, where a "
     "held point never slides (default inf)"),
    # The style terms (docs/equations.md, Style terms): each weight w divides the distance term
    # by e for every 1/w units of what it penalises.
    ("--target-speed", "style", "target_speed", float,
     "forward speed to match instead of going as far as possible, in --speed-unit; the "
     "distance term becomes v T - |D - v T| (default 0 = off)"),
    ("--speed-unit", "style", "speed_unit", SPEED_UNITS,
     f"unit of --target-speed: metres (m/s) or bodies (body lengths per second) (default "
     f"{_NEW.style.speed_unit})"),
    ("--upright-weight", "style", "upright_weight", float,
     "penalise the body's mean turn from its drawn pose: the distance term is divided by e per "
     f"1/W radians (default {_NEW.style.upright_weight:g} = off)"),
    ("--regularity-weight", "style", "regularity_weight", float,
     "penalise a stride that does not repeat: the distance term is divided by e per 1/W body "
     "lengths of closure error (how far the pose one stride later misses) (default "
     f"{_NEW.style.regularity_weight:g} = off)"),
    ("--smoothness-weight", "style", "smoothness_weight", float,
     "penalise the bob and lurch of the centre of mass: the distance term is divided by e per "
     f"1/W units of rms jerk, in sqrt(g^3 / body length) (default "
     f"{_NEW.style.smoothness_weight:g} = off)"),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of `evolve` (docs/formats.md, The command line); defaults are None so that
    --resume can tell which settings were given (the help says the default of a new run)."""
    parser.add_argument("model", metavar="MODEL", help="model text file")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    for flag, dest, kind, text in _OPTIONS:
        _add_option(parser, flag, dest, kind, text)
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes (default: every core); never changes the result")
    backend.add_argument(parser, default=None)
    for flag, _, dest, kind, text in _GROUP_OPTIONS:
        _add_option(parser, flag, dest, kind, text)
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in DIR from its checkpoint")
    parser.add_argument("--overwrite", action="store_true",
                        help="start afresh even if DIR holds a run")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object per line on stdout")
    parser.add_argument("--watch-stdin", action="store_true",
                        help="stop (as on SIGTERM) when stdin closes: the parent has gone")
    dask_eval.add_arguments(parser)


def _add_option(parser, flag, dest, kind, text) -> None:
    """An option of a setting: `kind` bool gives --x and --no-x, a tuple its choices."""
    if kind is bool:
        parser.add_argument(flag, dest=dest, action=argparse.BooleanOptionalAction,
                            default=None, help=text)
    elif isinstance(kind, tuple):
        parser.add_argument(flag, dest=dest, choices=kind, default=None, help=text)
    else:
        parser.add_argument(flag, dest=dest, type=kind, default=None, help=text)


def _given(args) -> tuple[dict, dict]:
    """Settings named on the command line: EvolveSettings fields, and per group of settings
    ("terrain", "physics") the fields of that group."""
    given = {dest: getattr(args, dest) for _, dest, _, _ in _OPTIONS
             if getattr(args, dest, None) is not None}
    for name in ("workers", "backend"):
        if getattr(args, name, None) is not None:
            given[name] = getattr(args, name)
    groups = {}
    for _, group, dest, _, _ in _GROUP_OPTIONS:
        if getattr(args, dest, None) is not None:
            groups.setdefault(group, {})[dest] = getattr(args, dest)
    return given, groups


def _settings_from_args(args) -> EvolveSettings:
    given, groups = _given(args)
    settings = EvolveSettings(**given)
    for group, values in groups.items():
        params = getattr(settings, group)
        try:
            setattr(settings, group, type(params).from_dict({**params.to_dict(), **values}))
        except ValueError as e:
            raise SettingsError(str(e)) from None
    settings.check()
    return settings


class _FlagParser(argparse.ArgumentParser):
    def error(self, message):
        raise SettingsError(message)


def _parse_flags(flags: list[str]):
    parser = _FlagParser(add_help=False)
    add_arguments(parser)
    return parser.parse_args(["MODEL", "--out", "DIR", *flags])


def settings_from_flags(flags: list[str]) -> EvolveSettings:
    """The settings a new run of `evolve` with these options would have, checked as the command
    checks them: a program that starts the command can refuse bad ones before it starts it.
    SettingsError names the first bad one."""
    return _settings_from_args(_parse_flags(flags))


def check_resume(path, model: Model, flags: list[str]) -> Evolution:
    """The run in the checkpoint at `path` as `evolve --resume` with these options would go on
    with it; or, as it would, CheckpointError for the checkpoint and SettingsError naming a
    setting the run was not made with."""
    run = load_checkpoint(path, model)
    _resume_settings(run, _parse_flags(flags), path)
    return run


class ResumeMismatch(SettingsError):
    """An option a resume cannot change, given another value than the run's: `option` is its
    flag, `made` the run's value, `given` the other."""

    def __init__(self, message, option, made, given):
        super().__init__(message)
        self.option, self.made, self.given = option, made, given


def _resume_settings(run: Evolution, args, path) -> None:
    """Apply the options a resume may change; refuse the ones that would make another run."""
    given, groups = _given(args)
    current = run.settings.to_dict()
    flags = {dest: flag for flag, dest, *_ in _OPTIONS}
    flags.update((dest, flag) for flag, _, dest, *_ in _GROUP_OPTIONS)
    for name, value, made, what in (
            *((n, v, current[n], n) for n, v in given.items() if n not in EvolveSettings.RESUMABLE),
            *((n, v, getattr(getattr(run.settings, group), n), f"{group} {n}")
              for group, values in groups.items() for n, v in values.items())):
        if value != made:
            raise ResumeMismatch(f"{path} was made with {what} {made!r}; cannot resume with "
                                 f"{value!r}: resume with the run's own, or start a new run",
                                 flags[name], made, value)
    for name in EvolveSettings.RESUMABLE:
        if name in given:
            setattr(run.settings, name, given[name])
    run.settings.check()
    if run.settings.generations < run.generation:
        raise SettingsError(behind_message(run.generation, run.settings.generations))


def behind_message(done: int, asked: int) -> str:
    """Why a resume for no more generations than its run has done goes nowhere: refused by
    `evolve` when fewer, by the add-on's Resume when as many too, in the same words."""
    than = "more than" if asked < done else "as many as"
    return (f"the run has {done} generations done, {than} the {asked} asked for: generations "
            f"count the run's total, so ask for more than {done} to go on")


def _percent(share) -> str:
    return "-" if share is None else f"{100 * share:.0f}%"


def _backend_for(choice: str, made_on: str | None, given: str | None, path: str) -> str:
    """The backend a run goes on with, which its checkpoint records. A resume goes on with the
    backend its checkpoint names unless --backend says otherwise; on another backend than the
    one it was evolved on it goes on, with a warning: the backends agree bit for bit where the
    compiled controller reaches numpy's tanh (kernel_numba.EXACT_TANH), to rounding elsewhere,
    so the continuation may differ from an uninterrupted run in the last bits. A run evolved on
    numba, resumed where numba cannot run, goes on with numpy, with the same warning."""
    try:
        name = backend.resolve(choice)
    except backend.BackendError as e:
        if given is not None or made_on is None:
            raise SettingsError(str(e)) from None
        name = "numpy"
        print(f"warning: numba cannot run here ({backend.why_not_numba()})", file=sys.stderr)
    if made_on in ("numpy", "numba") and name != made_on:
        print(f"warning: {path} was evolved on the {made_on} backend and goes on on {name}: "
              "the backends agree to rounding, so the continuation may differ in the last bits "
              "from a run that never changed backend", file=sys.stderr)
    return name


class _Output:
    def __init__(self, as_json: bool):
        self.as_json = as_json
        self.diagnosis = None

    def event(self, event: dict) -> None:
        if event["event"] == "generation":
            self.warn(event)
        if self.as_json:
            print(json.dumps(event), flush=True)
        elif event["event"] == "generation":
            champion = event["champion"]
            print(f"generation {event['generation']}/{event['generations']}  "
                  f"best {event['best']:.3f}  mean {event['mean']:.3f}  "
                  f"elapsed {format_clock(event['elapsed'])}  eta {format_clock(event['eta'])}  "
                  f"| champion {champion['speed'] or 0:.2f} m/s, tilt {champion['tilt'] or 0:.0f}°"
                  f"  | fell {_percent(event['fell'])}, broke physics "
                  f"{_percent(event['unphysical'])}, backwards {_percent(event['backwards'])}",
                  flush=True)
        elif event["event"] == "compiling":
            print(backend.compiling_message(event["about_s"]), flush=True)
        elif event["event"] == "start":
            print(f"evolving {event['model']}: population {event['population']}, "
                  f"{_generations_to_go(event['generation'], event['generations'])}, into "
                  f"{event['out']}, on {event['evaluation']}", flush=True)
        elif event["event"] == "done" and event["best"] is None:
            print(f"done after {event['generation']} generations: nothing evolved yet",
                  flush=True)
        elif event["event"] == "done":
            ever = ""
            if event["best_ever"] > event["best"]:
                ever = (f"; best ever {event['best_ever']:.3f} in generation "
                        f"{event['best_ever_generation']}: "
                        f"{os.path.join(event['out'], BEST_EVER_FILE)}")
            print(f"done after {event['generation']} generations, best fitness "
                  f"{event['best']:.3f}: {os.path.join(event['out'], BEST_FILE)}{ever}",
                  flush=True)
        elif event["event"] == "stopped":
            print(f"stopped after {event['generation']} generations; resume with --resume",
                  file=sys.stderr, flush=True)

    def warn(self, event: dict) -> None:
        """A generation in which no one scored above 0: why, on stderr, once per cause."""
        diagnosis = event.get("diagnosis")
        if diagnosis and diagnosis.split(";")[-1] != (self.diagnosis or "").split(";")[-1]:
            print(f"warning: generation {event['generation']}: {diagnosis}", file=sys.stderr,
                  flush=True)
        self.diagnosis = diagnosis or self.diagnosis

    def error(self, message: str) -> None:
        print(f"error: {message}", file=sys.stderr, flush=True)
        if self.as_json:
            print_error_event(message)


def _generations_to_go(done: int, total: int) -> str:
    """The generations a run is about to evolve, numbered as the generation lines number them
    (1 is the first)."""
    if done >= total:
        return f"all {total} generations done"
    span = f"generation {total}" if done + 1 == total else f"generations {done + 1} to {total}"
    return span + (f" ({done} done)" if done else "")


def _watch_stdin() -> None:
    """A daemon thread: when stdin reaches EOF the parent is gone, so stop as on SIGTERM."""
    def watch():
        # os.read, not sys.stdin: a thread blocked inside a buffered reader holds its lock, and a
        # worker forked meanwhile would deadlock closing its copy of stdin.
        try:
            fd = sys.stdin.fileno()
            while os.read(fd, 4096):
                pass
        except (OSError, ValueError, AttributeError):
            pass
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, name="creeper-watch-stdin", daemon=True).start()


def _lock(out: str) -> runlock.RunLock:
    """The run folder's lock for this process (RunLocked naming the holder if another has it)."""
    lock = runlock.take(out)
    if lock.took_over:
        print(f"{out}: taking over from {runlock.describe(lock.took_over)}, which ended "
              "without letting go of it", file=sys.stderr, flush=True)
    return lock


def run(args) -> int:
    """`python -m creeper_addon evolve …`: EXIT_OK done, EXIT_BAD_INPUT bad input, EXIT_FAILED
    a worker or the cluster failed, EXIT_STOPPED stopped."""
    output = _Output(bool(getattr(args, "json", False)))
    stop = StopSignal()
    stop.install()
    out = args.out
    path = os.path.join(out, CHECKPOINT_FILE)
    run = None
    try:
        where = dask_eval.address_from_args(args)
        model, warnings = read_model(args.model)
        for w in warnings:
            print(w, file=sys.stderr)
        if args.resume and not os.path.exists(path):
            raise SettingsError(f"{path} does not exist: nothing to resume")
        if not args.resume:
            _refuse_a_run_there(out, path, args)
            run = Evolution.start(model, _settings_from_args(args))
            run.settings.backend = _backend_for(run.settings.backend, None, args.backend, path)
            check_ground(model, run.settings)
        if os.path.exists(out) and not os.path.isdir(out):
            raise SettingsError(f"--out {out} is a file, not a folder")
        if args.watch_stdin:
            _watch_stdin()
        with contextlib.ExitStack() as held:
            if args.resume:
                held.enter_context(_lock(out))  # before the checkpoint: a writer may advance it
                run = load_checkpoint(path, model)
                made_on = run.settings.backend
                _resume_settings(run, args, path)
                run.settings.backend = _backend_for(run.settings.backend, made_on, args.backend,
                                                    path)
                check_ground(model, run.settings)
            # Reached before a new run's folder is made: a cluster that cannot be had changes
            # nothing.
            evaluator = None if where is None else held.enter_context(
                dask_eval.DaskEvaluator(run.model, run.settings, where))
            if not args.resume:
                os.makedirs(out, exist_ok=True)
                held.enter_context(_lock(out))
                _refuse_a_run_there(out, path, args)    # made meanwhile by another process
            evolve(run, out, report=output.event, stop=stop, evaluator=evaluator)
    except Stopped:
        output.event({"event": "stopped", "generation": run.generation if run else 0})
        return EXIT_STOPPED
    except (ModelError, SettingsError, CheckpointError, TerrainError, GenomeError, RunLocked,
            dask_eval.DaskSetupError) as e:
        output.error(str(e))
        return EXIT_BAD_INPUT
    except BrokenPipeError:
        raise               # stdout's reader went away: the command line stops quietly
    except OSError as e:
        output.error(f"{getattr(e, 'filename', None) or out}: {e.strerror or e}")
        return EXIT_BAD_INPUT
    except WorkerError as e:
        output.error(f"{e}; the run can resume from its checkpoint" if e.died else str(e))
        return EXIT_FAILED
    best, ever = run.best_genome(), run.best_ever_genome()
    output.event({"event": "done", "generation": run.generation,
                  "best": None if best is None else best.fitness,
                  "best_ever": None if ever is None else ever.fitness,
                  "best_ever_generation": None if ever is None else ever.generation, "out": out})
    return EXIT_OK


def _refuse_a_run_there(out: str, path: str, args) -> None:
    if os.path.exists(path) and not args.overwrite:
        raise SettingsError(f"{out} already holds a run; pass --resume to continue it "
                            "or --overwrite to start afresh")
