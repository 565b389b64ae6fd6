"""Throughput of the batched simulation (`python -m creeper_addon bench`), every backend side by side.

The figure of merit is particle-steps per second per core: points × individuals × steps advanced per
second of wall time, for the bundled biped at population 100 with the default time step, terrain
collisions on, self-collision off, driven by random networks. The backends (numpy, and numba where it
runs) take turns, so that the machine's other load falls on both alike; each figure is the best of
`repeats`. The compiled backend's first rollout in a new process also pays for importing numba and
for compiling the kernel, or loading it from the cache: timed in fresh processes, with an empty
cache and then with the cache that run left.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor

from . import backend
from .bundled import bundled_model_path
from .model import read_model
from .physics import PhysicsParams
from .replay import random_network
from .simulate import ControlParams
from .terrain import TerrainParams, random_terrain

POPULATION = 100
SECONDS = 10.0
REPEATS = 7
"""Runs of each figure, the best kept: a compiled rollout of this size takes a tenth of a second,
and on the project's shared 2-core machine three runs in a row moved one figure by up to 40%
(13.1-18.8 M particle-steps/s within five minutes of an idle hour)."""


def _rollout_timing(job: tuple) -> dict:
    seed, name = job
    model, _ = read_model(bundled_model_path("biped"))
    net = random_network(model, seed, n=POPULATION)
    terrains = [random_terrain(TerrainParams(), seed * POPULATION + k) for k in range(POPULATION)]
    physics = PhysicsParams()
    start = time.perf_counter()
    backend.rollout(model, net, terrains, SECONDS, physics, ControlParams(), backend=name)
    wall = time.perf_counter() - start
    steps = round(SECONDS / physics.dt)
    return {"wall_s": wall, "particle_steps": steps * POPULATION * model.n_points,
            "simulated_s": SECONDS * POPULATION, "points": model.n_points}


def backends_here() -> list[str]:
    """numpy, and numba where it runs."""
    return ["numpy"] + (["numba"] if backend.numba_available() else [])


def run(repeats: int = REPEATS, backends: list[str] | None = None) -> dict:
    """Time one process alone, then one process per core at once, for each backend in turn."""
    backends = backends or backends_here()
    for name in backends:
        _rollout_timing((0, name))      # compiled (or loaded) before any timing
    one = {name: [] for name in backends}
    for _ in range(repeats):
        for name in backends:
            one[name].append(_rollout_timing((0, name)))
    cores = os.cpu_count() or 1
    walls = {name: [] for name in backends}
    many = {}
    with ProcessPoolExecutor(max_workers=cores) as pool:
        for name in backends:           # start the workers, and their kernels, before timing
            list(pool.map(_rollout_timing, [(k, name) for k in range(cores)]))
        for _ in range(repeats):
            for name in backends:
                start = time.perf_counter()
                many[name] = list(pool.map(_rollout_timing, [(k, name) for k in range(cores)]))
                walls[name].append(time.perf_counter() - start)
    first = one[backends[0]][0]
    result = {"model": "biped", "points": first["points"], "population": POPULATION,
              "seconds_per_individual": SECONDS, "repeats": repeats, "backends": {}}
    for name in backends:
        best = min(one[name], key=lambda m: m["wall_s"])
        wall_all = min(walls[name])
        total_steps = sum(m["particle_steps"] for m in many[name])
        result["backends"][name] = {
            "one_process": {
                "particle_steps_per_s": best["particle_steps"] / best["wall_s"],
                "simulated_s_per_wall_s": best["simulated_s"] / best["wall_s"],
            },
            "all_cores": {
                "cores": cores,
                "particle_steps_per_s_per_core": total_steps / wall_all / cores,
                "particle_steps_per_s": total_steps / wall_all,
                "simulated_s_per_wall_s": sum(m["simulated_s"] for m in many[name]) / wall_all,
            },
        }
    if "numba" in backends:
        result["numba_first_call"] = first_call_times()
    return result


_FIRST_CALL = """
import json, sys, time
start = time.perf_counter()
from creeper_addon import backend
assert backend.numba_available(), backend.why_not_numba()
imported = time.perf_counter()
from creeper_addon.bundled import bundled_model_path
from creeper_addon.model import read_model
from creeper_addon.replay import random_network
from creeper_addon.terrain import flat_terrain
model, _ = read_model(bundled_model_path("biped"))
called = time.perf_counter()
backend.rollout(model, random_network(model, 0), [flat_terrain()], 0.1, backend="numba")
print(json.dumps({"import_s": imported - start, "first_rollout_s": time.perf_counter() - called}))
"""


def first_call_times() -> dict:
    """Seconds a new process spends importing numba and on its first (tiny) numba rollout, with
    an empty compile cache (the kernel compiles) and then with a warm one (it loads)."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    times = {}
    with tempfile.TemporaryDirectory(prefix="creeper-numba-cache-") as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache,
               "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}
        for label in ("empty_cache", "warm_cache"):
            done = subprocess.run([sys.executable, "-c", _FIRST_CALL], env=env, cwd=root,
                                  capture_output=True, text=True, check=True)
            times[label] = json.loads(done.stdout.strip().splitlines()[-1])
    return times


def format_result(r: dict) -> str:
    names = list(r["backends"])
    figures = r["backends"]
    cores = figures[names[0]]["all_cores"]["cores"]

    def row(label, pick, unit):
        return f"  {label:<22}" + "".join(f"{pick(figures[n]):>12.2f}" for n in names) + unit
    lines = [
        f"biped ({r['points']} points), population {r['population']}, "
        f"{r['seconds_per_individual']:g} s each, default time step, terrain collisions on, "
        f"best of {r['repeats']}, backends in turn",
        f"  {'':<22}" + "".join(f"{n:>12}" for n in names),
        row("one process", lambda f: f["one_process"]["particle_steps_per_s"] / 1e6,
            "  M particle-steps/s"),
        row(f"{cores} cores, per core",
            lambda f: f["all_cores"]["particle_steps_per_s_per_core"] / 1e6,
            "  M particle-steps/s"),
        row(f"{cores} cores, whole machine",
            lambda f: f["all_cores"]["particle_steps_per_s"] / 1e6, "  M particle-steps/s"),
        row(f"{cores} cores, simulated",
            lambda f: f["all_cores"]["simulated_s_per_wall_s"], "  simulated s per wall s"),
    ]
    first = r.get("numba_first_call")
    if first:
        empty, warm = first["empty_cache"], first["warm_cache"]
        lines.append(f"  numba's first rollout in a new process: {empty['first_rollout_s']:.1f} s "
                     f"with an empty cache (compiling), {warm['first_rollout_s']:.2f} s with a "
                     f"warm one; importing numba {warm['import_s']:.1f} s")
    elif "numba" not in names:
        lines.append(f"  numba: {backend.why_not_numba()}")
    return "\n".join(lines)
