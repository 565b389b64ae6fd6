"""Wall time of one generation evaluated on a Dask LocalCluster (`evolve --dask local:N`) against
the same generation on N local worker processes (`evolve --workers N`), side by side.

    python tools/bench_dask.py [--workers 2] [--populations 100 400 1600] [--seconds 30]
                               [--repeats 2] [--model models/biped.txt]

Each population's first generation (seed 1) is evaluated alternately by the two, --repeats times
each, after the cluster has started (its start is reported apart: a run pays it once). The
fitnesses of the two are checked to be identical. Besides the wall time (median), the CPU time
of every process involved (this one, with the LocalCluster's scheduler, and the workers) is
summed: on a machine shared with other work, the wall time mostly measures the others, the CPU
time what each way of evaluating costs.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
import psutil

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from creeper_addon import dask_eval  # noqa: E402  (the checkout's engine)
from creeper_addon.evaluation import Evaluator  # noqa: E402
from creeper_addon.evolve import Evolution  # noqa: E402
from creeper_addon.model import read_model  # noqa: E402
from creeper_addon.settings import EvolveSettings  # noqa: E402


def cpu_seconds(pids) -> float:
    """User and system CPU time of this process and of the processes `pids` so far."""
    total = time.process_time()
    for pid in pids:
        times = psutil.Process(pid).cpu_times()
        total += times.user + times.system
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--populations", type=int, nargs="+", default=[100, 400, 1600])
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--model", default=os.path.join(ROOT, "models", "biped.txt"))
    args = parser.parse_args()
    model = read_model(args.model)[0]
    print(f"{model.name}, {args.seconds:g} s trials, {args.workers} workers, "
          f"{os.cpu_count()} cores (load average {os.getloadavg()[0]:.1f} at the start)")
    print(f"{'population':>10} {'local s':>9} {'dask s':>9} {'overhead':>9} "
          f"{'local cpu s':>12} {'dask cpu s':>11} {'overhead':>9}")
    for population in args.populations:
        settings = EvolveSettings(population=population, seconds=args.seconds, seed=1)
        genes = Evolution.start(model, settings).genes
        started = time.perf_counter()
        # Local workers first: forked before the cluster's threads exist.
        with Evaluator(model, settings, args.workers) as local, \
                dask_eval.DaskEvaluator(model, settings, dask_eval.parse_address(
                    f"local:{args.workers}", timeout=120)) as cluster:
            start_cost = time.perf_counter() - started
            pids = {"local": [p.pid for p in local.pool.processes],
                    "dask": list(cluster.client.run(os.getpid).values())}
            times = {"local": [], "dask": []}
            cpu = {"local": [], "dask": []}
            results = {}
            for _ in range(args.repeats):
                for name, evaluator in (("local", local), ("dask", cluster)):
                    t, c = time.perf_counter(), cpu_seconds(pids[name])
                    results[name] = evaluator.evaluate(genes, 0)
                    times[name].append(round(time.perf_counter() - t, 2))
                    cpu[name].append(round(cpu_seconds(pids[name]) - c, 2))
        assert all(np.array_equal(a, b) for a, b in zip(results["local"], results["dask"]))
        here, there = np.median(times["local"]), np.median(times["dask"])
        here_cpu, there_cpu = np.median(cpu["local"]), np.median(cpu["dask"])
        print(f"{population:>10} {here:>9.2f} {there:>9.2f} {100 * (there / here - 1):>8.1f}% "
              f"{here_cpu:>12.2f} {there_cpu:>11.2f} {100 * (there_cpu / here_cpu - 1):>8.1f}%"
              f"   (cluster start {start_cost:.1f} s; wall {times}, cpu {cpu}; load average "
              f"{os.getloadavg()[0]:.1f})", flush=True)


if __name__ == "__main__":
    main()
