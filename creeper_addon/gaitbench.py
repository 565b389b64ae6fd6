"""`python -m creeper_addon bench --gait`: do the bundled creatures really learn to walk?

For each creature in models/ (or given with --models, or every model in a --creatures folder) and
each seed, evolve with the default settings, then let the champion of the last generation walk on
fresh random terrain (never used in training) for --walk-seconds and report the centre of mass
distance in metres and in body lengths, credited as evolution credits it (a creature that falls
counts the share of the trial before its fall; see EvolveSettings.fall_angle), its speed in body
lengths per second and its worst tilt from the drawn pose. Beside it stands the creature's floor
(issue 17): the best of --sine random open-loop sine drives (sine.py) on flat ground, trials as
long and scored as evolution's. Each champion's walk cycle on flat ground (cycle.py: period,
stride, speed, the closure error before closing, and how far the period is from the heights' and
the touch sensors' estimates) goes into the table too, or the reason it has none. Then time a
paper-scale run (population 100, 30 s, 150 generations, the biped) and report generations per
minute. The bench's own wall and CPU time (and the machine's load) close the
report: it is part of the job.
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import replace

import numpy as np

from . import backend, ga
from .bundled import bundled_model_path, bundled_model_paths
from .cli_common import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, BadInput, Parser
from .cycle import CycleError, walk_cycle
from .evaluation import Evaluator, WorkerError, default_workers
from .evolve import CHECKPOINT_FILE, Evolution, evolve
from .model import ModelError, read_model
from .settings import MAX_SECONDS, EvolveSettings
from .sine import SINE_DRIVES, sine_floor
from .terrain import flat_terrain

FRESH_GENERATION = 1 << 40
"""Terrains for the test walk come from this generation index, which no run reaches."""
FRESH_TERRAINS = 5
WALK_SECONDS = 30.0
"""Simulated seconds of each test walk: issue 17's targets are body lengths in 30 s."""
SEEDS = 10
TARGET_BODY_LENGTHS = 5.0


def fresh_walk(run: Evolution, n: int = FRESH_TERRAINS,
               seconds: float = WALK_SECONDS) -> dict:
    """The run's champion on `n` fresh terrains for `seconds`, in the run's other settings, each
    (n,): "distance" (m, credited by the fall rule), "body_speed" (the centre of mass's whole
    travel over `seconds`, body lengths per second), "worst_tilt" (degrees, the most its body
    turned from the drawn pose) and "fell" (bool); as evolution judges a trial, which ends at
    the fall: travel and tilt up to it."""
    genes = np.tile(run.best["genes"], (n, 1))
    settings = replace(run.settings, seconds=seconds)
    _, distance, _, measures = Evaluator(run.model, settings, workers=1).evaluate_trials(
        genes, FRESH_GENERATION)
    fell = measures["fell"]
    return {"distance": distance,
            "body_speed": measures["travel"] / seconds / run.model.body_length,
            "worst_tilt": np.degrees(measures["worst_tilt"]),
            "fell": np.zeros(n, dtype=bool) if fell is None else fell & ~measures["unphysical"]}


CYCLE_FIGURES = ("period_s", "stride_m", "speed_m_s", "closure_error_pct", "repeat_share",
                 "heights_period_s", "touch_period_s")
CYCLE_MISSES = ("heights_miss_frames", "touch_miss_frames")
"""Frames between the period and the heights' and touch sensors' estimates (Cycle.period_misses)."""


def cycle_figures(model, genome) -> dict:
    """The genome's walk cycle (one stride, cycle.walk_cycle's defaults) as a row's figures;
    None each, and the reason in "cycle_refused", for a gait that has none."""
    try:
        cycle = walk_cycle(model, genome)
    except CycleError as e:
        return {**dict.fromkeys(CYCLE_FIGURES + CYCLE_MISSES), "cycle_refused": str(e)}
    return {**{k: getattr(cycle, k) for k in CYCLE_FIGURES},
            **dict(zip(CYCLE_MISSES, cycle.period_misses())), "cycle_refused": None}


def _parser():
    p = Parser(prog="python -m creeper_addon bench --gait", description=__doc__.split("\n\n")[0])
    p.add_argument("--models", nargs="*", metavar="MODEL",
                   help="model files (default: every bundled models/*.txt)")
    p.add_argument("--creatures", metavar="DIR",
                   help="also every model file (*.txt) in the folder DIR, such as the test "
                   "creatures nobody tuned for in tests/creatures")
    p.add_argument("--sine", type=int, default=SINE_DRIVES, metavar="N",
                   help="the floor of each creature: the best of N random open-loop sine drives "
                   "on flat ground (default %(default)s; 0: no floor)")
    p.add_argument("--seeds", type=int, default=SEEDS,
                   help="evolve with seeds 1..N per creature (default %(default)s; fewer to "
                   "explore)")
    p.add_argument("--generations", type=int, default=EvolveSettings.generations,
                   help="generations of each run (default %(default)s)")
    p.add_argument("--population", type=int, default=EvolveSettings.population,
                   help="individuals per generation (default %(default)s)")
    p.add_argument("--seconds", type=float, default=EvolveSettings.seconds,
                   help="simulated seconds per trial (default %(default)g)")
    p.add_argument("--walk-seconds", type=float, default=WALK_SECONDS,
                   help="simulated seconds of each test walk on fresh terrain (default "
                   "%(default)g)")
    p.add_argument("--workers", type=int, default=None,
                   help="worker processes (default: every core); never changes the result")
    p.add_argument("--out", metavar="DIR",
                   help="keep every run's files in DIR/CREATURE-seedN (default: keep none)")
    p.add_argument("--no-timing", action="store_true", help="skip the paper-scale timing")
    p.add_argument("--timing-generations", type=int, default=150,
                   help="generations of the paper-scale timing (default %(default)s)")
    p.add_argument("--json", action="store_true", help="print the results as one JSON object")
    backend.add_argument(p)
    return p


def main(argv=None) -> int:
    try:
        args = _parser().parse_args(argv)
    except SystemExit as e:     # --help
        return e.code
    except BadInput as e:
        print(e, file=sys.stderr)
        return EXIT_BAD_INPUT
    workers = args.workers or default_workers()
    try:
        # A file given twice (by --models and in the --creatures folder) runs once.
        given = {}
        for path in (args.models or []) + folder_models(args.creatures):
            given.setdefault(os.path.realpath(path), path)
        models = [read_model(p)[0] for p in list(given.values()) or bundled_model_paths()]
        base = EvolveSettings(generations=args.generations, population=args.population,
                              seconds=args.seconds, workers=workers,
                              backend=backend.resolve(args.backend))
        _check_runs(args, models, base)
    except (ModelError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    clock = Clock()
    try:
        rows, timing = _measure(args, models, base, workers)
    except WorkerError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_FAILED
    spent = clock.spent()
    if args.json:
        print(json.dumps({"runs": rows, "timing": timing, "bench": spent}))
    else:
        print(_table(rows, args.generations, args.population, args.seconds, args.sine,
                     args.walk_seconds))
        if timing:
            print(f"\npaper scale ({timing['model']}, population 100, 30 s, "
                  f"{timing['generations']} generations, {workers} workers, "
                  f"{timing['backend']} backend): "
                  f"{timing['minutes']:.2f} min, {timing['generations_per_minute']:.1f} "
                  "generations/minute")
        print(f"\nthis bench: {spent['wall_s']:.0f} s wall, {spent['cpu_s']:.0f} s CPU "
              f"({workers} worker{'s' if workers > 1 else ''}, {base.backend} backend), load average "
              f"{_load_text(spent['load_start'])} at the start, "
              f"{_load_text(spent['load_end'])} at the end")
    return EXIT_OK


class Clock:
    """Wall and CPU time (this process and its ended workers) since it was made, and the
    machine's load, which moves wall times on a shared machine."""

    def __init__(self):
        self.wall, self.cpu, self.load = time.monotonic(), self.cpu_now(), _load()

    @staticmethod
    def cpu_now() -> float:
        t = os.times()
        return t.user + t.system + t.children_user + t.children_system

    def spent(self) -> dict:
        """{"wall_s", "cpu_s", "load_start", "load_end"}; a load is the 1-minute load
        average, None where the system has none."""
        return {"wall_s": time.monotonic() - self.wall, "cpu_s": self.cpu_now() - self.cpu,
                "load_start": self.load, "load_end": _load()}


def _load() -> float | None:
    try:
        return os.getloadavg()[0]
    except (AttributeError, OSError):       # Windows has no load average
        return None


def _load_text(load) -> str:
    return "unknown" if load is None else f"{load:.1f}"


def _measure(args, models, base: EvolveSettings, workers: int):
    """The gait table's rows (printed as they come) and the paper-scale timing (None if not
    asked for)."""
    rows = []
    for model in models:
        floor = sine_floor(model, base, args.sine) if args.sine else None
        for seed in range(1, args.seeds + 1):
            settings = replace(base, seed=seed)
            out = os.path.join(args.out, f"{model.name}-seed{seed}") if args.out else None
            clock = Clock()
            run = evolve(Evolution.start(model, settings), out, workers=workers)
            spent = clock.spent()
            walk = fresh_walk(run, seconds=args.walk_seconds)
            walked = walk["distance"]
            history = np.array(run.history)
            row = {"model": model.name, "seed": seed, "body_length": model.body_length,
                   "distance": float(walked.mean()), "distance_min": float(walked.min()),
                   "body_lengths": float(walked.mean() / model.body_length),
                   "body_speed": float(walk["body_speed"].mean()),
                   "worst_tilt_deg": float(walk["worst_tilt"].max()),
                   "falls": int(walk["fell"].sum()),
                   "best_first": float(history[0].max()), "mean_first": float(history[0].mean()),
                   "best_last": float(history[-1].max()), "mean_last": float(history[-1].mean()),
                   "floor_body_lengths": floor["body_lengths"] if floor else None,
                   "minutes": spent["wall_s"] / 60, "cpu_s": spent["cpu_s"],
                   **cycle_figures(model, run.best_genome())}
            rows.append(row)
            print(_row_text(row), file=sys.stderr, flush=True)

    timing = None
    if not args.no_timing:
        biped = next((m for m in models if m.name == "biped"), None) or \
            read_model(bundled_model_path("biped"))[0]
        # The paper's GA, as this timing has always run it.
        settings = EvolveSettings(population=100, seconds=30.0,
                                  generations=args.timing_generations, seed=1, workers=workers,
                                  backend=base.backend, mu_mut=ga.MU_MUT, final_trials=0)
        # Compiled (or loaded) here first, and inherited by the workers: the timing is the
        # run's, not the compiler's (bench reports that).
        backend.rollout(biped, None, [flat_terrain(biped)], 0.1, backend=base.backend)
        started = time.monotonic()
        evolve(Evolution.start(biped, settings), workers=workers)
        minutes = (time.monotonic() - started) / 60
        timing = {"model": biped.name, "population": 100, "seconds": 30.0,
                  "generations": args.timing_generations, "workers": workers,
                  "backend": base.backend,
                  "minutes": minutes, "generations_per_minute": args.timing_generations / minutes}
    return rows, timing


def _check_runs(args, models, settings: EvolveSettings) -> None:
    """Refuse, before anything runs, what the runs could not do or would overwrite."""
    if args.generations < 1 or args.seeds < 1 or args.timing_generations < 1:
        raise ValueError("--generations, --seeds and --timing-generations must be at least 1: "
                         "a champion needs a generation")
    if args.sine < 0:
        raise ValueError(f"--sine {args.sine}: the floor needs 0 (none) or more drives")
    if not (settings.physics.dt <= args.walk_seconds <= MAX_SECONDS):
        raise ValueError(f"--walk-seconds {args.walk_seconds:g}: a test walk needs one step "
                         f"({settings.physics.dt:.4g} s) to {MAX_SECONDS:g} s")
    for model in models:
        Evolution.start(model, settings)      # refuses what evolve would: a model without muscles
    if args.out is None:
        return
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise ValueError(f"--out {args.out} is a file, not a folder")
    for model in models:
        for seed in range(1, args.seeds + 1):
            folder = os.path.join(args.out, f"{model.name}-seed{seed}")
            if os.path.exists(os.path.join(folder, CHECKPOINT_FILE)):
                raise ValueError(f"{folder} already holds a run; choose another --out")


def _cycle_text(row) -> str:
    """The row's walk cycle: period s, stride m, speed m/s, closure error %, the frames to the
    heights' and the touch sensors' estimates ("-" for none); or "no cycle"."""
    if row["cycle_refused"] is not None:
        return f"{'no cycle':>30}"
    misses = " ".join(f"{'-' if m is None else f'{m:+.2f}':>7}"
                      for m in (row["heights_miss_frames"], row["touch_miss_frames"]))
    return (f"{row['period_s']:7.3f} {row['stride_m']:7.3f} {row['speed_m_s']:6.3f} "
            f"{row['closure_error_pct']:8.2f} {misses}")


def folder_models(folder: str | None) -> list[str]:
    """The model files (*.txt) in `folder`, sorted by name; none for None."""
    if folder is None:
        return []
    if not os.path.isdir(folder):
        raise ValueError(f"--creatures {folder}: not a folder")
    paths = [os.path.join(folder, n) for n in sorted(os.listdir(folder)) if n.endswith(".txt")]
    if not paths:
        raise ValueError(f"--creatures {folder}: the folder holds no model files (*.txt)")
    return paths


def _row_text(row) -> str:
    cycle = (f"no walk cycle ({row['cycle_refused']})" if row["cycle_refused"] is not None else
             f"walk cycle {row['period_s']:.3f} s, {row['stride_m']:.3f} m, "
             f"{row['speed_m_s']:.3f} m/s, closure error {row['closure_error_pct']:.2f}%, "
             "heights / touch " + " / ".join("none" if m is None else f"{m:+.2f}" for m in
                                             (row["heights_miss_frames"],
                                              row["touch_miss_frames"])) + " frames off")
    return (f"{row['model']:<10} seed {row['seed']}: {row['distance']:6.2f} m = "
            f"{row['body_lengths']:5.1f} body lengths (min {row['distance_min']:.2f} m), "
            f"{row['body_speed']:.3f} body lengths/s, worst tilt {row['worst_tilt_deg']:.0f}°, "
            f"fell on {row['falls']} of {FRESH_TERRAINS}; "
            f"best fitness {row['best_first']:.2f} -> {row['best_last']:.2f}, mean "
            f"{row['mean_first']:.2f} -> {row['mean_last']:.2f}; {cycle}; "
            f"{row['minutes']:.1f} min, {row['cpu_s']:.0f} CPU s"
            + ("" if row["floor_body_lengths"] is None else
               f"; sine floor {row['floor_body_lengths']:.1f} body lengths"))


def _table(rows, generations, population, seconds, drives, walk_seconds=WALK_SECONDS) -> str:
    lines = [f"Centre-of-mass distance in {walk_seconds:g} s on {FRESH_TERRAINS} fresh random "
             f"terrains (mean) by the champion after {generations} generations of {population} "
             f"({seconds:g} s trials), its speed (mean, body lengths per second), worst tilt "
             "(degrees, the most of the walks) and falls, and its walk cycle on flat ground "
             "(period, stride, speed, closure error before closing, and the frames from the "
             "period to the heights' and the touch sensors' estimates at the nearest multiple)",
             f"{'creature':<10} {'seed':>4} {'metres':>7} {'body lengths':>12} "
             f"{'BL/s':>6} {'tilt°':>5} {'falls':>5} "
             f"{'floor BL':>8} {'best fitness':>13} {'mean fitness':>13}  "
             f">= {TARGET_BODY_LENGTHS:g} BL "
             f"{'period s':>8} {'stride m':>7} {'m/s':>6} {'closure %':>8} "
             f"{'Δh fr':>7} {'Δt fr':>7}"]
    for r in rows:
        floor = r["floor_body_lengths"]
        lines.append(f"{r['model']:<10} {r['seed']:>4} {r['distance']:7.2f} "
                     f"{r['body_lengths']:12.1f} {r['body_speed']:6.3f} "
                     f"{r['worst_tilt_deg']:5.0f} {r['falls']:5d} "
                     f"{'-' if floor is None else f'{floor:.1f}':>8} "
                     f"{r['best_last']:13.2f} {r['mean_last']:13.2f}  "
                     f"{'yes' if r['body_lengths'] >= TARGET_BODY_LENGTHS else 'no':>8} "
                     f"{_cycle_text(r)}")
    for name in dict.fromkeys(r["model"] for r in rows):
        mine = [r for r in rows if r["model"] == name]
        reach = ", ".join(f"{sum(r['body_lengths'] >= goal for r in mine)} >= {goal:g}"
                          for goal in (TARGET_BODY_LENGTHS, 2 * TARGET_BODY_LENGTHS))
        floor = mine[0]["floor_body_lengths"]
        beats = "" if floor is None else (
            f"; {sum(r['body_lengths'] > floor for r in mine)} beat the floor ({floor:.1f})")
        lines.append(f"{name}: of {len(mine)} seeds, {reach} body lengths (body length "
                     f"{mine[0]['body_length']:.2f} m); median "
                     f"{np.median([r['body_lengths'] for r in mine]):.1f} body lengths, "
                     f"{np.median([r['body_speed'] for r in mine]):.3f} body lengths/s, worst "
                     f"tilt {np.median([r['worst_tilt_deg'] for r in mine]):.0f}°{beats}")
    if any(r["floor_body_lengths"] is not None for r in rows):
        lines.append(f"floor: the best of {drives} random open-loop sine drives on flat ground, "
                     f"in {seconds:g} s trials scored as evolution scores them")
    lines += [f"no walk cycle for {r['model']} seed {r['seed']}: {r['cycle_refused']}"
              for r in rows if r["cycle_refused"] is not None]
    return "\n".join(lines)
