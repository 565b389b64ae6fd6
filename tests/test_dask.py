"""Evaluation on a real Dask cluster (worker processes): the same fitnesses as a local run bit for
bit, a worker killed mid-generation costs time and not results, a scheduler that goes away or
an address that answers nothing is a one-line error, and a worker with another engine version
is refused. One LocalCluster serves the module: starting one takes seconds."""

import json
import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")
import dask  # noqa: E402  (with distributed)

import creeper_addon
from creeper_addon import dask_eval, runfiles
from creeper_addon import evolve as ev
from creeper_addon.evaluation import Evaluator, WorkerError
from creeper_addon.settings import EvolveSettings
from creeper_addon.terrain import TerrainParams
from creeper_addon.model import read_model

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIPED = os.path.join(ROOT, "models", "biped.txt")
LOOPBACK = "127.0.0.1:0"
"""Where the clusters' own HTTP servers listen: this machine only, any free port."""


@pytest.fixture(scope="module")
def cluster():
    with dask.config.set(dask_eval.LOCAL_WORKER_CONFIG), distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=LOOPBACK,
                                  silence_logs=logging.CRITICAL) as c:
        yield c


@pytest.fixture(scope="module")
def biped():
    return read_model(BIPED)[0]


def local_fitnesses(model, settings, genes, generation):
    with Evaluator(model, settings, workers=1) as evaluator:
        return evaluator.evaluate(genes, generation)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_a_cluster_gives_the_fitnesses_of_a_local_run_bit_for_bit(cluster, biped):
    settings = EvolveSettings(population=9, seconds=2.0, seed=11, terrain=TerrainParams(
        bump_height=0.05))
    run = ev.Evolution.start(biped, settings)
    where = dask_eval.parse_address(cluster.scheduler_address)
    with dask_eval.DaskEvaluator(biped, settings, where) as evaluator:
        for generation in range(2):
            on_cluster = evaluator.evaluate(run.genes, generation)
            here = local_fitnesses(biped, settings, run.genes, generation)
            for a, b in zip(on_cluster, here):
                assert a.tobytes() == b.tobytes()
            run.advance(on_cluster[0])


def test_a_worker_killed_mid_generation_costs_time_not_results(cluster, biped):
    # numpy: a generation long enough (seconds, not the compiled kernel's tens of milliseconds)
    # for a worker to be killed while it runs.
    settings = EvolveSettings(population=8, seconds=8.0, seed=4, backend="numpy")
    run = ev.Evolution.start(biped, settings)
    undisturbed = local_fitnesses(biped, settings, run.genes, 0)
    client = distributed.Client(cluster, set_as_default=False)
    try:
        pids = client.run(os.getpid)
        with dask_eval.DaskEvaluator(biped, settings,
                                     dask_eval.parse_address(cluster.scheduler_address)) as ev_:
            result = {}
            worker = threading.Thread(target=lambda: result.update(
                value=ev_.evaluate(run.genes, 0)))
            worker.start()
            deadline = time.monotonic() + 60
            while not any(client.processing().values()):
                assert time.monotonic() < deadline, "no batch started"
                time.sleep(0.05)
            busy = next(w for w, keys in client.processing().items() if keys)
            os.kill(pids[busy], signal.SIGKILL)
            worker.join(timeout=120)
            assert not worker.is_alive()
        assert pids[busy] not in client.run(os.getpid).values(), "the worker did die"
        for a, b in zip(result["value"], undisturbed):
            assert a.tobytes() == b.tobytes()
    finally:
        client.close()
        cluster.wait_for_workers(2, timeout=60)    # its nanny restarts it for the next test


def test_an_address_that_answers_nothing_is_one_line_within_the_timeout(biped):
    settings = EvolveSettings(population=2, seconds=1.0)
    where = dask_eval.parse_address(f"tcp://127.0.0.1:{free_port()}", timeout=2)
    started = time.monotonic()
    with pytest.raises(WorkerError) as failed:
        dask_eval.DaskEvaluator(biped, settings, where)
    assert time.monotonic() - started < 15
    message = str(failed.value)
    assert "\n" not in message
    assert message.startswith(f"cannot reach the Dask scheduler at {where.address} with a "
                              "worker within 2 s")


@pytest.mark.parametrize("address, options, message", [
    ("local:0", {}, "local:N needs a whole number of worker processes from 1 to 256"),
    ("local:two", {}, "local:N needs a whole number"),
    ("http://farm:8786", {}, "expected tcp://HOST:PORT, tls://HOST:PORT or local:N"),
    ("farm:8786", {}, "expected tcp://HOST:PORT"),
    ("tls://farm:8786", {}, "a tls:// scheduler needs --dask-tls-ca and --dask-tls-cert"),
    ("tcp://farm:8786", {"tls_ca": "ca.pem"}, "the --dask-tls-* options need a tls:// address"),
    ("tls://farm:8786", {"tls_ca": "missing-ca.pem", "tls_cert": "missing.pem"},
     "--dask-tls-ca missing-ca.pem: no such file"),
])
def test_a_bad_address_or_certificate_option_is_named(address, options, message):
    with pytest.raises(dask_eval.DaskSetupError, match=message.replace("*", r"\*")):
        dask_eval.parse_address(address, **options)


def _engine_of_version(tmp_path, version: str) -> str:
    """A copy of the engine that says it is another version: another installation's."""
    site = tmp_path / "other-site"
    shutil.copytree(os.path.join(ROOT, "creeper_addon"), site / "creeper_addon",
                    ignore=shutil.ignore_patterns("__pycache__"))
    init = site / "creeper_addon" / "__init__.py"
    init.write_text(init.read_text().replace(f'"{creeper_addon.__version__}"', f'"{version}"'))
    return str(site)


def start_worker(address, *, pythonpath=None):
    env = {**os.environ, "PYTHONPATH": pythonpath or ROOT}
    return subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                             "--nthreads", "1", "--no-nanny", "--dashboard-address", LOOPBACK],
                            cwd="/", env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)


def test_a_worker_with_another_engine_version_is_refused_naming_both(tmp_path, biped):
    settings = EvolveSettings(population=2, seconds=1.0)
    with distributed.LocalCluster(n_workers=0, processes=True, host="127.0.0.1",
                                  dashboard_address=LOOPBACK,
                                  silence_logs=logging.CRITICAL) as empty:
        worker = start_worker(empty.scheduler_address,
                              pythonpath=_engine_of_version(tmp_path, "0.0.7"))
        try:
            with pytest.raises(WorkerError) as refused:
                dask_eval.DaskEvaluator(biped, settings, dask_eval.parse_address(
                    empty.scheduler_address, timeout=60))
        finally:
            worker.kill()
            worker.wait()
    message = str(refused.value)
    assert "has Creeper 0.0.7, this process Creeper " + creeper_addon.__version__ in message
    assert "\n" not in message


def _certificates(folder, name: str) -> dict:
    """A certificate authority of our own and a certificate it signed for 127.0.0.1."""
    folder.mkdir()
    ca_key, ca, key, csr, cert = (str(folder / f) for f in (
        "ca.key", "ca.pem", "node.key", "node.csr", "node.pem"))
    openssl = shutil.which("openssl")
    if openssl is None:
        pytest.skip("openssl is needed to make test certificates")

    def run(*args):
        subprocess.run([openssl, *args], check=True, capture_output=True)

    run("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", ca_key, "-out", ca,
        "-days", "2", "-subj", f"/CN={name} test CA")
    run("req", "-newkey", "rsa:2048", "-nodes", "-keyout", key, "-out", csr,
        "-subj", "/CN=127.0.0.1")
    extensions = folder / "san.cnf"
    extensions.write_text("subjectAltName=IP:127.0.0.1,DNS:localhost\n")
    run("x509", "-req", "-in", csr, "-CA", ca, "-CAkey", ca_key, "-CAcreateserial",
        "-out", cert, "-days", "2", "-extfile", str(extensions))
    return {"tls_ca": ca, "tls_cert": cert, "tls_key": key}


def test_a_tls_cluster_is_used_with_certificates_and_refuses_others(tmp_path, biped):
    ours = _certificates(tmp_path / "ours", "farm")
    strangers = _certificates(tmp_path / "strangers", "elsewhere")
    security = distributed.Security(
        tls_ca_file=ours["tls_ca"], tls_scheduler_cert=ours["tls_cert"],
        tls_scheduler_key=ours["tls_key"], tls_worker_cert=ours["tls_cert"],
        tls_worker_key=ours["tls_key"], tls_client_cert=ours["tls_cert"],
        tls_client_key=ours["tls_key"], require_encryption=True)
    settings = EvolveSettings(population=3, seconds=1.0, seed=8)
    genes = ev.Evolution.start(biped, settings).genes
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  protocol="tls://", host="127.0.0.1", security=security,
                                  dashboard_address=LOOPBACK,
                                  silence_logs=logging.CRITICAL) as tls:
        assert tls.scheduler_address.startswith("tls://")
        where = dask_eval.parse_address(tls.scheduler_address, timeout=30, **ours)
        with dask_eval.DaskEvaluator(biped, settings, where) as evaluator:
            on_cluster = evaluator.evaluate(genes, 0)
        for a, b in zip(on_cluster, local_fitnesses(biped, settings, genes, 0)):
            assert a.tobytes() == b.tobytes()
        with pytest.raises(WorkerError) as refused:
            dask_eval.DaskEvaluator(biped, settings, dask_eval.parse_address(
                tls.scheduler_address, timeout=3, **strangers))
        assert str(refused.value).startswith(f"cannot reach the Dask scheduler at "
                                             f"{tls.scheduler_address}")
        assert "\n" not in str(refused.value)


# --- evolve --dask ---------------------------------------------------------------------------

EVOLVE = [sys.executable, "-m", "creeper_addon", "evolve"]
SMALL_RUN = ["--population", "6", "--seconds", "1.0", "--hidden", "3", "--seed", "5"]


def evolve(*args, timeout=180):
    return subprocess.run([*EVOLVE, *map(str, args)], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


def run_files(folder) -> dict:
    return {name: (folder / name).read_bytes() for name in runfiles.OUTPUTS}


def test_evolve_on_a_cluster_writes_the_files_of_a_local_run(cluster, worm_file, tmp_path):
    here, there, local = tmp_path / "here", tmp_path / "there", tmp_path / "local"
    # No --workers: the run's settings, in its files, are then those of a cluster's run.
    assert evolve(worm_file, "--out", here, "--generations", 3, *SMALL_RUN).returncode == 0
    on_cluster = evolve(worm_file, "--out", there, "--generations", 3, *SMALL_RUN, "--json",
                        "--dask", cluster.scheduler_address)
    assert on_cluster.returncode == 0, on_cluster.stderr
    start = json.loads(on_cluster.stdout.splitlines()[0])
    assert start["evaluation"] == f"the Dask scheduler at {cluster.scheduler_address}"
    assert run_files(there) == run_files(here)
    on_one_machine = evolve(worm_file, "--out", local, "--generations", 3, *SMALL_RUN,
                            "--dask", "local:2")
    assert on_one_machine.returncode == 0, on_one_machine.stderr
    assert "on a local Dask cluster of 2 worker processes" in on_one_machine.stdout
    assert run_files(local) == run_files(here)


def test_a_scheduler_that_goes_away_stops_the_run_in_one_line_and_resume_goes_on(
        cluster, worm_file, tmp_path):
    whole, broken = tmp_path / "whole", tmp_path / "broken"
    assert evolve(worm_file, "--out", whole, "--generations", 4, *SMALL_RUN).returncode == 0
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler",
                                  "--host", "127.0.0.1", "--port", str(port),
                                  "--dashboard-address", LOOPBACK],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    worker = start_worker(address)
    try:
        proc = subprocess.Popen([*EVOLVE, worm_file, "--out", str(broken), "--generations",
                                 "100000", *SMALL_RUN, "--json", "--dask", address,
                                 "--dask-timeout", "60"], cwd=ROOT, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        for line in proc.stdout:
            if json.loads(line)["event"] == "generation":
                break
        scheduler.kill()
        _, stderr = proc.communicate(timeout=60)
    finally:
        scheduler.kill()
        worker.kill()
        scheduler.wait()
        worker.wait()
    assert proc.returncode == 1, stderr
    assert stderr.startswith(f"error: lost the Dask scheduler at {address}")
    assert stderr.endswith("; the run can resume from its checkpoint\n") and stderr.count(
        "\n") == 1, stderr
    resumed = evolve(worm_file, "--out", broken, "--resume", "--generations", 4,
                     "--dask", cluster.scheduler_address)
    assert resumed.returncode == 0, resumed.stderr
    assert run_files(broken) == run_files(whole)


def test_an_address_that_cannot_work_is_one_line_and_changes_nothing(worm_file, tmp_path):
    out = tmp_path / "run"
    for args, code, message in (
            (["--dask", "http://farm:8786"], 2, "expected tcp://HOST:PORT"),
            (["--dask-tls-ca", "ca.pem"], 2, "--dask-tls-* options need --dask tls://"),
            (["--dask", f"tcp://127.0.0.1:{free_port()}", "--dask-timeout", "2"], 1,
             "cannot reach the Dask scheduler at tcp://127.0.0.1:")):
        started = time.monotonic()
        p = evolve(worm_file, "--out", out, "--generations", 2, *SMALL_RUN, *args)
        assert time.monotonic() - started < 60
        assert p.returncode == code, p.stderr
        assert p.stderr.startswith("error: ") and message in p.stderr
        assert p.stderr.count("\n") == 1, p.stderr
