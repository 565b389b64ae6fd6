"""Evaluation on a Dask cluster (`evolve --dask ADDRESS`): each generation's individuals go in
contiguous batches to the cluster's workers, their fitnesses come back; the GA, checkpoints and
events stay in the calling process.

What travels is data: the model's text, the settings (terrain parameters among them), a batch of
genes with its generation and first index; back come distances and energies. The workers import
the engine from their own installation (`pip install creeper[dask]`), and a worker whose engine
is another version is refused. Each individual's terrain comes from (seed, generation, index)
and a batch's rollout does not depend on which others share it, so any split over any workers
gives the fitnesses of a local run bit for bit. A worker that dies mid-batch costs time: the
scheduler runs its batches again elsewhere.

Dask distributed is imported only when a cluster is used: the engine needs numpy alone.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import json
import logging
import math
import os
import sys
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from . import __version__
from .evaluation import WorkerError, _answer, _Task, scored
from .model import format_model, parse_model
from .settings import EvolveSettings

CONNECT_TIMEOUT = 10.0
"""Seconds to reach a scheduler and find a worker there before giving up with a message."""
BATCHES_PER_THREAD = 1
"""Batches per worker thread of the cluster in each generation. More would balance uneven
workers and lose less to a dying one, but a batch's rollouts share each step's numpy work, so
the local workers' one batch each is also the cheapest here (tools/bench_dask.py)."""
LOCAL_MAX = 256
"""Largest N of --dask local:N."""


class DaskSetupError(ValueError):
    """A --dask address or certificate option that cannot work; str() names it."""


@dataclass(frozen=True)
class ClusterAddress:
    """Where --dask points: a scheduler `address` (tcp:// or tls://) or, with `local` set, a
    LocalCluster of that many worker processes started here."""
    address: str | None = None
    local: int | None = None
    tls_ca: str | None = None
    tls_cert: str | None = None
    tls_key: str | None = None
    timeout: float = CONNECT_TIMEOUT

    def describe(self) -> str:
        if self.local is not None:
            return f"a local Dask cluster of {self.local} worker processes"
        return f"the Dask scheduler at {self.address}"


def parse_address(text: str, tls_ca=None, tls_cert=None, tls_key=None,
                  timeout: float = CONNECT_TIMEOUT) -> ClusterAddress:
    """ClusterAddress of `--dask TEXT` and its certificate options; DaskSetupError if they
    cannot work (checked before anything starts, so a typo is a one-line error)."""
    tls = (tls_ca, tls_cert, tls_key)
    if text.startswith("local:"):
        count = text[len("local:"):]
        if not count.isdigit() or not 1 <= int(count) <= LOCAL_MAX:
            raise DaskSetupError(f"--dask {text}: local:N needs a whole number of worker "
                                 f"processes from 1 to {LOCAL_MAX}")
        if any(tls):
            raise DaskSetupError("--dask-tls-* options are for a tls:// scheduler address")
        return ClusterAddress(local=int(count), timeout=timeout)
    scheme, sep, rest = text.partition("://")
    if not sep or scheme not in ("tcp", "tls") or not rest:
        raise DaskSetupError(f"--dask {text}: expected tcp://HOST:PORT, tls://HOST:PORT or "
                             "local:N")
    if scheme == "tcp" and any(tls):
        raise DaskSetupError(f"--dask {text}: the --dask-tls-* options need a tls:// address")
    if scheme == "tls":
        if not (tls_ca and tls_cert):
            raise DaskSetupError(f"--dask {text}: a tls:// scheduler needs --dask-tls-ca and "
                                 "--dask-tls-cert (and --dask-tls-key unless the certificate "
                                 "file holds the key)")
        for flag, path in zip(("--dask-tls-ca", "--dask-tls-cert", "--dask-tls-key"), tls):
            if path is not None and not os.path.isfile(path):
                raise DaskSetupError(f"{flag} {path}: no such file")
    return ClusterAddress(address=text, tls_ca=tls_ca, tls_cert=tls_cert, tls_key=tls_key,
                          timeout=timeout)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """evolve's options for a cluster."""
    parser.add_argument("--dask", metavar="ADDRESS", default=None,
                        help="evaluate on a Dask cluster: tcp://HOST:PORT or tls://HOST:PORT of "
                             "its scheduler, or local:N for N worker processes here; the result "
                             "is the same as without")
    parser.add_argument("--dask-tls-ca", metavar="FILE", default=None,
                        help="certificate authority that signed the tls:// scheduler's and "
                             "workers' certificates")
    parser.add_argument("--dask-tls-cert", metavar="FILE", default=None,
                        help="this client's certificate for a tls:// scheduler")
    parser.add_argument("--dask-tls-key", metavar="FILE", default=None,
                        help="the private key of --dask-tls-cert, if not in that file")
    parser.add_argument("--dask-timeout", metavar="SECONDS", type=float, default=CONNECT_TIMEOUT,
                        help=f"give up reaching the scheduler and a worker after this long "
                             f"(default {CONNECT_TIMEOUT:g})")


def address_from_args(args) -> ClusterAddress | None:
    if getattr(args, "dask", None) is None:
        if any(getattr(args, f"dask_tls_{k}", None) for k in ("ca", "cert", "key")):
            raise DaskSetupError("--dask-tls-* options need --dask tls://HOST:PORT")
        return None
    timeout = args.dask_timeout
    if not (math.isfinite(timeout) and 0 < timeout <= 3600):
        raise DaskSetupError(f"--dask-timeout must be a number of seconds from 0 to 3600, "
                             f"not {timeout!r}")
    return parse_address(args.dask, args.dask_tls_ca, args.dask_tls_cert, args.dask_tls_key,
                         timeout)


# --- on a worker -----------------------------------------------------------------------------

_TASKS: OrderedDict[str, _Task] = OrderedDict()
"""A worker's evaluation tasks by the digest of their model and settings, newest last: built
once per run rather than per batch (a farm's worker serves several runs, hence a few)."""
_TASKS_KEPT = 8


SLOW_MALLOC = "MALLOC_TRIM_THRESHOLD_"
"""Set by a Dask nanny for its worker (distributed.nanny.pre-spawn-environ), it fixes glibc's
mmap threshold at 128 KiB, so that every large temporary array of a rollout is mapped and
zero-filled afresh: a batch of 800 bipeds took 3.7 times the CPU time."""


LOCAL_WORKER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    f"distributed.nanny.pre-spawn-environ.{SLOW_MALLOC}": None,
}
"""Dask's configuration for the workers of local:N: neither SLOW_MALLOC nor the workers'
sampling profiler, which costs CPU time and GIL switches in every batch."""


def worker_facts() -> tuple:
    """(the version of the engine this worker imports, whether SLOW_MALLOC is set): Client.run
    calls it on every worker."""
    return __version__, SLOW_MALLOC in os.environ


def evaluate_batch(model_text: str, settings: dict, genes: np.ndarray, generation: int,
                   first: int) -> tuple:
    """On a worker: (this worker's address, its engine's version, _answer of the batch) for
    individuals first, first + 1, … of `generation`."""
    digest = hashlib.sha256((model_text + json.dumps(settings, sort_keys=True))
                            .encode("utf-8")).hexdigest()
    task = _TASKS.get(digest)
    if task is None:
        task = _Task(parse_model(model_text, "model")[0], EvolveSettings.from_dict(settings))
        _TASKS[digest] = task
        while len(_TASKS) > _TASKS_KEPT:
            _TASKS.popitem(last=False)
    _TASKS.move_to_end(digest)
    worker = _distributed().get_worker().address
    return worker, __version__, _answer(task, (genes, generation, first))


# --- in the client ---------------------------------------------------------------------------

def _distributed():
    """The distributed package, or a DaskSetupError saying how to get it."""
    try:
        return importlib.import_module("distributed")
    except ImportError:
        raise DaskSetupError("--dask needs Dask distributed in the Python that runs the "
                             "evolution: pip install 'creeper[dask]' (or distributed)") from None


def _first_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    return f"{type(error).__name__}: {text[0]}" if text else type(error).__name__


class DaskEvaluator:
    """evolve.Evaluator's interface, evaluating on a Dask cluster."""

    def __init__(self, model, settings: EvolveSettings, where: ClusterAddress):
        self.where = where.describe()
        """Where the generations go, for the start event and the user."""
        self.settings = settings
        self._task = _Task(model, settings)
        """Scores the batches' answers as a local evaluation does."""
        self._model_text = format_model(model)
        self._settings = settings.to_dict()
        self._token = os.urandom(4).hex()
        self._generation, self._futures, self._failure = None, [], None
        """What submit started, for collect."""
        self.cluster = self.client = None
        distributed = _distributed()
        # The evaluator reports a failure in one line; distributed's logs would add tracebacks
        # (of its reconnection attempts, say) to the command's output.
        # (Dask's configuration gives some of its loggers levels of their own.)
        for name in ["distributed", *logging.root.manager.loggerDict]:
            if name.split(".")[0] == "distributed":
                logging.getLogger(name).setLevel(logging.CRITICAL)
        try:
            if where.local is not None:
                # On this machine only: its HTTP server too, on any free port.
                with importlib.import_module("dask").config.set(LOCAL_WORKER_CONFIG):
                    self.cluster = distributed.LocalCluster(
                        n_workers=where.local, threads_per_worker=1, processes=True,
                        host="127.0.0.1", dashboard_address="127.0.0.1:0",
                        silence_logs=logging.CRITICAL)
                self.client = distributed.Client(self.cluster, timeout=where.timeout)
            else:
                security = (distributed.Security(
                    tls_ca_file=where.tls_ca, tls_client_cert=where.tls_cert,
                    tls_client_key=where.tls_key, require_encryption=True)
                    if where.address.startswith("tls://") else None)
                self.client = distributed.Client(where.address, timeout=where.timeout,
                                                 security=security, set_as_default=False)
            self.client.wait_for_workers(1, timeout=where.timeout)
        except BaseException as e:
            self.close()
            if isinstance(e, (OSError, TimeoutError, ValueError)):
                raise WorkerError(f"cannot reach {where.describe()} with a worker within "
                                  f"{where.timeout:g} s: {_first_line(e)}") from None
            raise
        self._check_versions()

    def _check_versions(self) -> None:
        facts = self.client.run(worker_facts, on_error="return")
        for worker, fact in sorted(facts.items()):
            self._check_version(worker, fact if isinstance(fact, BaseException) else fact[0])
        slow = sorted(w for w, fact in facts.items() if isinstance(fact, tuple) and fact[1])
        if slow:
            more = f" and {len(slow) - 1} more" if len(slow) > 1 else ""
            print(f"warning: Dask worker {slow[0]}{more} runs with {SLOW_MALLOC} set, which "
                  "makes rollouts 2-4 times slower: start workers with "
                  f"DASK_DISTRIBUTED__NANNY__PRE_SPAWN_ENVIRON__{SLOW_MALLOC}=None",
                  file=sys.stderr, flush=True)

    def _check_version(self, worker: str, version) -> None:
        if isinstance(version, BaseException):
            self.close()
            raise WorkerError(f"Dask worker {worker} cannot run the Creeper engine "
                              f"({_first_line(version)}): install creeper {__version__} there")
        if version != __version__:
            self.close()
            raise WorkerError(f"Dask worker {worker} has Creeper {version}, this process "
                              f"Creeper {__version__}: install the same version on every "
                              "worker")

    def evaluate(self, genes: np.ndarray, generation: int):
        """(fitness, distance, energy), each (N,), as evaluation.Evaluator.evaluate."""
        return self.evaluate_trials(genes, generation)[:3]

    def evaluate_trials(self, genes: np.ndarray, generation: int):
        """(fitness, distance, energy, measures), as evaluation.Evaluator.evaluate_trials."""
        self.submit(genes, generation)
        return self.collect()

    def submit(self, genes: np.ndarray, generation: int) -> None:
        """Start evaluating a generation on the cluster, as evaluation.Evaluator.submit."""
        distributed = _distributed()
        self._generation, self._futures, self._failure = generation, [], None
        try:
            if self.client.status != "running":
                raise distributed.CancelledError("the connection is closed")
            threads = max(1, sum(self.client.nthreads().values()))
            batches = np.array_split(np.arange(len(genes)),
                                     min(len(genes), BATCHES_PER_THREAD * threads))
            self._futures = [self.client.submit(
                evaluate_batch, self._model_text, self._settings, genes[b], generation,
                int(b[0]), pure=False, key=f"creeper-{self._token}-g{generation}-i{int(b[0])}")
                for b in batches if len(b)]
        except (distributed.CancelledError, OSError, TimeoutError) as e:
            self._failure = e           # for collect to report

    def collect(self):
        """(fitness, distance, energy, measures) of the generation last submitted."""
        distributed = _distributed()
        generation, futures, self._futures = self._generation, self._futures, []
        try:
            if self._failure is not None:
                raise self._failure
            results = self.client.gather(futures)
        except distributed.KilledWorker as e:
            raise WorkerError(f"a batch of generation {generation} killed Dask workers "
                              f"repeatedly ({_first_line(e)})", died=True) from None
        except (distributed.CancelledError, OSError, TimeoutError) as e:
            # The scheduler went away (a reset connection, or the client gave up reconnecting).
            raise WorkerError(f"lost {self.where} ({_first_line(e)})", died=True) from None
        finally:
            for future in futures:
                future.release()
        parts = []
        for worker, version, (outcome, value) in results:
            if version != __version__:
                self._check_version(worker, version)    # one that joined during the run
            if outcome == "failed":
                raise WorkerError(f"an evaluation on a Dask worker failed: {value}")
            parts.append(value)
        return scored(self._task, parts)

    def close(self) -> None:
        if self.client is not None:
            try:
                self.client.close(timeout=2)
            except Exception:
                pass        # a scheduler already gone: nothing left to tell it
            self.client = None
        if self.cluster is not None:
            try:
                self.cluster.close(timeout=10)
            except Exception:
                pass
            self.cluster = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
