"""Studies on Dask (issue 11): a real ``dask scheduler`` and ``dask worker`` processes on
127.0.0.1, the embedded LocalCluster, a worker killed with SIGKILL, a client interrupted with
SIGINT and resumed, a task that raises, and bad study files.

Tasks are the linear model's in-process loop for one day (a few tenths of a second each).
Where a test must act while the study is half done (a worker killed, the client interrupted),
the tasks wait at a gate the test holds (tests/dask_gate.py, a Dask worker preload): the test
lets a given number of tasks through, so what has finished when it acts is decided by the
test, not by how slow a task is. Every process is started by the test and stopped in a
fixture's finally; every wait is on a condition with a bounded timeout.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import uuid
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml
from aps_study.store import Dataset, is_run_column
from conftest import MARK, ROOT, end_run, nodes_of, reap, run_processes, wait_until
from dask_gate import Gate

BIN = Path(sys.executable).parent
TIMEOUT_S = 120.0


def _study(tmp: Path, name: str, seeds: list[int], policies: list[str], **extra) -> Path:
    f = tmp / f"{name}.yaml"
    f.write_text(yaml.safe_dump({
        "name": name, "model": "linear", "system": str(ROOT / "offline/configs/paper.yaml"),
        "scenario": str(ROOT / "scenarios/paper_day.yaml"), "policies": policies,
        "days": 1, "seeds": seeds, **extra}))
    return f


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "aps_study.cli", *args]


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(_cli(*args), capture_output=True, text=True, timeout=TIMEOUT_S,
                          check=False)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _comparable(out: Path) -> list[dict]:
    """The dataset's rows without the columns that say how they ran (worker, wall time)."""
    return [{k: v for k, v in r.items() if not is_run_column(k)} for r in Dataset(out).rows()]


def _n_workers(address: str) -> int:
    from distributed import Client

    with Client(address, timeout="10s") as c:
        return len(c.scheduler_info()["workers"])


@pytest.fixture()
def gate(tmp_path):
    """The tasks' gate (tests/dask_gate.py), closed: no task runs before the test says so."""
    g = Gate(tmp_path / "gate")
    try:
        yield g
    finally:
        g.open_all()  # nothing left waiting on it when the processes are stopped


@pytest.fixture()
def cluster(gate):
    """A scheduler and two single-threaded workers (no nanny, so SIGKILL kills the worker),
    their tasks behind ``gate``."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs: list[subprocess.Popen] = []
    log = open(os.devnull, "w")  # noqa: SIM115 - closed in finally
    try:
        procs.append(subprocess.Popen(
            [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port),
             "--no-dashboard"], stdout=log, stderr=log))
        wait_until(lambda: socket.socket().connect_ex(("127.0.0.1", port)) == 0, "the scheduler",
              proc=procs[0])
        for i in range(2):
            procs.append(subprocess.Popen(
                [str(BIN / "dask"), "worker", address, "--nthreads", "1", "--no-nanny",
                 "--no-dashboard", "--host", "127.0.0.1", "--name", f"w{i}"],
                stdout=log, stderr=log, env={**os.environ, **gate.env()}))
        wait_until(lambda: _n_workers(address) == 2, "two workers")
        yield address, procs
    finally:
        gate.open_all()
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=15)
        log.close()


def test_external_scheduler_and_local_cluster_give_identical_rows(tmp_path, cluster, gate):
    address, _ = cluster
    gate.open_all()  # no test signal needed: every task runs at once
    study = _study(tmp_path, "six", [1, 2, 3], ["periodic", "self-triggered"])
    r = _run("run", str(study), "--out", str(tmp_path / "ext"), "--scheduler", address,
             "--quiet")
    assert r.returncode == 0, r.stderr
    r = _run("run", str(study), "--out", str(tmp_path / "loc"), "--workers", "2", "--quiet")
    assert r.returncode == 0, r.stderr
    ext, loc = _comparable(tmp_path / "ext"), _comparable(tmp_path / "loc")
    assert len(ext) == 6 and {x["status"] for x in Dataset(tmp_path / "ext").rows()} == {"ok"}
    assert ext == loc
    # Both workers of the external cluster took part, and the rows came back to the client.
    assert len({x["run_worker"] for x in Dataset(tmp_path / "ext").rows()}) == 2
    assert len(list((tmp_path / "ext" / "traces").glob("*.json"))) == 6
    # Resume: nothing left to run.
    r = _run("run", str(study), "--out", str(tmp_path / "ext"), "--scheduler", address,
             "--quiet")
    assert r.returncode == 0 and "6 already" in r.stdout and " 0 run" in r.stdout


def test_worker_killed_mid_study_every_task_once(tmp_path, cluster, gate):
    address, procs = cluster
    workers = {p.pid: p for p in procs[1:]}
    seeds = list(range(1, 9))
    study = _study(tmp_path, "kill", seeds, ["periodic", "self-triggered"])
    out = tmp_path / "out"
    client = subprocess.Popen(_cli("run", str(study), "--out", str(out), "--scheduler",
                                   address, "--window", "2", "--quiet"),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # Two tasks through the gate and back; then (--window 2) two more are in flight and
        # held at the gate: the study is at 2 of 16, and stays there until the test says.
        gate.release(2)
        done = wait_until(lambda: len(Dataset(out).status()) >= 2 and Dataset(out).status(),
                          "two finished tasks", TIMEOUT_S, proc=client)

        def held() -> list[tuple[int, str]]:
            return [(pid, key) for pid, key in gate.waiting() if key not in done]
        # The worker holding a task (not an idle one) is killed while it holds it.
        victim, victim_key = wait_until(lambda: held() and held()[0],
                                        "a task held at the gate", TIMEOUT_S, proc=client)
        workers[victim].send_signal(signal.SIGKILL)
        workers[victim].wait(timeout=10)
        n_at_kill = len(Dataset(out).status())  # sampled after the kill: nothing could finish
        gate.open_all()
        _, stderr = client.communicate(timeout=TIMEOUT_S)
    finally:
        if client.poll() is None:
            client.kill()
            client.wait(timeout=10)
    assert client.returncode == 0, stderr
    assert n_at_kill == 2  # the kill came mid-study: 2 of 16 done, the killed worker's held
    files = sorted((out / "results").glob("*.parquet"))
    keys = [k for f in files for k in pq.read_table(f, columns=["key"]).column("key").to_pylist()]
    assert len(keys) == 16 and len(set(keys)) == 16
    assert not list((out / "results").glob(".*.tmp"))
    rows = Dataset(out).rows()
    assert {r["status"] for r in rows} == {"ok"}
    # The killed worker's task was run again, by the other worker; only tasks it finished
    # before the kill come from the victim.
    by_key = {r["key"]: r for r in rows}
    assert not by_key[victim_key]["run_worker"].endswith(f":{victim}")
    assert all(not r["run_worker"].endswith(f":{victim}") for k, r in by_key.items()
               if k not in done)


def test_interrupted_client_resumes_only_missing_tasks(tmp_path, gate):
    study = _study(tmp_path, "intr", list(range(1, 7)), ["periodic", "self-triggered"])
    out, ref = tmp_path / "out", tmp_path / "ref"
    # The client starts as under a terminal, SIGINT at its default: a shell ignores SIGINT
    # for its background jobs (CI run as `... &`), and an ignored SIGINT is inherited through
    # exec; a handled one (installed here for the fork) is reset to the default there.
    prev = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        client = subprocess.Popen(_cli("run", str(study), "--out", str(out), "--workers", "2",
                                       "--window", "2", "--quiet"),
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                  env={**os.environ, **gate.env()})
    finally:
        signal.signal(signal.SIGINT, prev)
    try:
        # Two tasks through and back, two more held at the gate: SIGINT at 2 of 12.
        gate.release(2)
        wait_until(lambda: len(Dataset(out).status()) >= 2, "two finished tasks", TIMEOUT_S,
                   proc=client)
        wait_until(lambda: len(gate.waiting()) >= 4, "two more tasks held at the gate", TIMEOUT_S,
                   proc=client)
        client.send_signal(signal.SIGINT)
        _, stderr = client.communicate(timeout=60)
    finally:
        if client.poll() is None:
            client.kill()
            client.wait(timeout=10)
    assert client.returncode == 130, stderr
    assert "interrupted" in stderr and "Traceback" not in stderr
    n1 = len(Dataset(out).status())
    assert n1 == 2
    gate.open_all()
    r = _run("run", str(study), "--out", str(out), "--workers", "2", "--quiet")
    assert r.returncode == 0, r.stderr
    assert f"{n1} already in" in r.stdout and f"{12 - n1} run" in r.stdout
    r = _run("run", str(study), "--out", str(ref), "--workers", "2", "--quiet")
    assert r.returncode == 0, r.stderr
    assert _comparable(out) == _comparable(ref)
    assert len(_comparable(ref)) == 12


def test_task_that_raises_is_recorded_and_the_rest_complete(tmp_path):
    # A CGM error bound of 5 mg/dL leaves no safe open-loop plan (alpha = 0): the run raises,
    # as the controller node refuses to start; the error-free runs complete.
    study = _study(tmp_path, "fail", [1], ["periodic", "self-triggered"],
                   options={"sensor_error_mg_dl": [0.0, 5.0]})
    out = tmp_path / "out"
    r = _run("run", str(study), "--out", str(out), "--workers", "2", "--retries", "1",
             "--quiet")
    assert r.returncode == 1, r.stderr
    rows = Dataset(out).rows()
    assert len(rows) == 4
    bad = [x for x in rows if x["opt_sensor_error_mg_dl"] == 5.0]
    good = [x for x in rows if x["opt_sensor_error_mg_dl"] == 0.0]
    assert {x["status"] for x in bad} == {"failed"} and {x["status"] for x in good} == {"ok"}
    for x in bad:
        assert x["attempts"] == 2 and x["error"].startswith("ValueError: alpha(5 mg/dL) = 0")
        assert x["transmissions"] is None
    assert all(x["transmissions"] > 0 for x in good)
    assert "2 failed" in r.stdout
    # Recorded once, in the rows: the workers do not log the failed tasks' tracebacks.
    assert "Traceback" not in r.stderr and "Compute Failed" not in r.stderr, r.stderr
    # The report lists the failures and is built from the rest.
    r = _run("report", str(out), "--no-figures")
    assert r.returncode == 0, r.stderr
    md = (out / "report.md").read_text()
    assert "2 tasks ok, 2 failed" in md and "alpha(5 mg/dL) = 0" in md
    assert "<table>" in (out / "report.html").read_text()


@pytest.mark.parametrize("sig", ["SIGKILL", "SIGTERM"])
def test_killed_study_leaves_no_graph_task_process(tmp_path, sig):
    """aps-study killed (SIGKILL, SIGTERM) while its embedded cluster's workers run graph
    tasks (each a harness with its node processes): no process of the study, its Dask
    workers, their harnesses and nodes, is left 5 s later."""
    study = _study(tmp_path, "graph", [1, 2], ["self-triggered"], graph=True)
    mark = uuid.uuid4().hex
    client = subprocess.Popen(_cli("run", str(study), "--out", str(tmp_path / "out"),
                                   "--workers", "2", "--quiet"),
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                              env={**os.environ, MARK: mark}, start_new_session=True)
    try:
        # Both tasks' graphs are up: every node of a harness is running.
        want = {"aps_plant.plant_node", "aps_cgm.cgm_node", "aps_controller.controller_node",
                "aps_pump.pump_node"}
        wait_until(lambda: want <= set(nodes_of(run_processes(mark))),
                   "the graph tasks' nodes", TIMEOUT_S, proc=client)
        end_run(client, getattr(signal, sig), mark)
    finally:
        reap(client)


BAD = [
    ("not: [valid", "not valid YAML"),
    ("- a list", "must be a mapping"),
    ("name: x\nmodel: quantum\nscenario: s.yaml\npolicies: [periodic]", "'model' must be"),
    ("name: x\nmodel: linear\nscenario: nowhere.yaml\npolicies: [periodic]", "cannot read"),
    ("name: x\nmodel: linear\nscenario: {sc}\npolicies: [bb]", "'policies' must be"),
    ("name: x\nmodel: linear\nscenario: {sc}\npolicies: [periodic]\nloss: [0.1]",
     "need 'graph: true'"),
    ("name: x\nmodel: linear\nscenario: {sc}\npolicies: [periodic]\ndays: -1", "'days'"),
    ("name: x\nmodel: linear\nscenario: {sc}\npolicies: [periodic]\ncolour: red",
     "unknown key 'colour'"),
]


@pytest.mark.parametrize(("text", "message"), BAD)
def test_bad_study_file_one_line_exit_2(tmp_path, text, message):
    f = tmp_path / "bad.yaml"
    f.write_text(text.format(sc=ROOT / "scenarios/paper_day.yaml"))
    r = _run("run", str(f), "--out", str(tmp_path / "out"))
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert message in r.stderr


def test_report_without_dataset_exit_2(tmp_path):
    r = _run("report", str(tmp_path))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "no results dataset" in r.stderr
