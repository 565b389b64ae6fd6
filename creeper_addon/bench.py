"""Throughput of the batched simulation (`python -m creeper_addon bench`).

The figure of merit is particle-steps per second per core: points × individuals × steps advanced per
second of wall time, for the bundled biped at population 100 with the default time step, terrain
collisions on, self-collision off, driven by random networks.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor

from .bundled import bundled_model_path
from .model import read_model
from .physics import PhysicsParams
from .replay import random_network
from .simulate import ControlParams, rollout
from .terrain import TerrainParams, random_terrain

POPULATION = 100
SECONDS = 10.0
REPEATS = 3


def _rollout_timing(seed: int) -> dict:
    model, _ = read_model(bundled_model_path("biped"))
    net = random_network(model, seed, n=POPULATION)
    terrains = [random_terrain(TerrainParams(), seed * POPULATION + k) for k in range(POPULATION)]
    physics = PhysicsParams()
    start = time.perf_counter()
    rollout(model, net, terrains, SECONDS, physics, ControlParams())
    wall = time.perf_counter() - start
    steps = round(SECONDS / physics.dt)
    return {"wall_s": wall, "particle_steps": steps * POPULATION * model.n_points,
            "simulated_s": SECONDS * POPULATION, "points": model.n_points}


def run(repeats: int = REPEATS) -> dict:
    """Time one process alone, then one process per core at once; each the best of `repeats`
    (the machine's other load only ever adds time)."""
    one = min((_rollout_timing(0) for _ in range(repeats)), key=lambda m: m["wall_s"])
    cores = os.cpu_count() or 1
    walls = []
    with ProcessPoolExecutor(max_workers=cores) as pool:
        list(pool.map(_rollout_timing, range(cores)))      # start the workers before timing
        for _ in range(repeats):
            start = time.perf_counter()
            many = list(pool.map(_rollout_timing, range(cores)))
            walls.append(time.perf_counter() - start)
    wall_all = min(walls)
    total_steps = sum(m["particle_steps"] for m in many)
    return {
        "model": "biped", "points": one["points"], "population": POPULATION,
        "seconds_per_individual": SECONDS, "repeats": repeats,
        "one_process": {
            "particle_steps_per_s": one["particle_steps"] / one["wall_s"],
            "simulated_s_per_wall_s": one["simulated_s"] / one["wall_s"],
        },
        "all_cores": {
            "cores": cores,
            "particle_steps_per_s_per_core": total_steps / wall_all / cores,
            "particle_steps_per_s": total_steps / wall_all,
            "simulated_s_per_wall_s": sum(m["simulated_s"] for m in many) / wall_all,
        },
    }


def format_result(r: dict) -> str:
    one, all_ = r["one_process"], r["all_cores"]
    return "\n".join([
        f"biped ({r['points']} points), population {r['population']}, "
        f"{r['seconds_per_individual']:g} s each, default time step, terrain collisions on, "
        f"best of {r['repeats']}",
        f"  one process : {one['particle_steps_per_s'] / 1e6:6.2f} M particle-steps/s, "
        f"{one['simulated_s_per_wall_s']:8.1f} simulated s per wall s",
        f"  {all_['cores']} cores     : {all_['particle_steps_per_s_per_core'] / 1e6:6.2f} M "
        f"particle-steps/s per core, {all_['simulated_s_per_wall_s']:8.1f} simulated s per wall s",
    ])
