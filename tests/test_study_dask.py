"""Studies on Dask (issue 11): a real ``dask scheduler`` and ``dask worker`` processes on
127.0.0.1, the embedded LocalCluster, a worker killed with SIGKILL, a client interrupted with
SIGINT and resumed, a task that raises, and bad study files.

Tasks are the linear model's in-process loop for one day (a few tenths of a second each).
Every process is started by the test and stopped in a fixture's finally; every wait is on a
condition with a bounded timeout.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml
from aps_study.store import Dataset, is_run_column
from conftest import ROOT, wait_until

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
def cluster():
    """A scheduler and two single-threaded workers (no nanny, so SIGKILL kills the worker)."""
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
                stdout=log, stderr=log))
        wait_until(lambda: _n_workers(address) == 2, "two workers")
        yield address, procs
    finally:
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


def test_external_scheduler_and_local_cluster_give_identical_rows(tmp_path, cluster):
    address, _ = cluster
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


def test_worker_killed_mid_study_every_task_once(tmp_path, cluster):
    address, procs = cluster
    seeds = list(range(1, 9))
    study = _study(tmp_path, "kill", seeds, ["periodic", "self-triggered"], days=3)
    out = tmp_path / "out"
    # 3-day tasks and --window 2 (at most two in flight): the workers cannot finish the study
    # while the test (descheduled on a loaded machine) sees two rows and kills a worker.
    client = subprocess.Popen(_cli("run", str(study), "--out", str(out), "--scheduler",
                                   address, "--window", "2", "--quiet"),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        n_at_kill = wait_until(lambda: len(Dataset(out).status()) >= 2 and len(Dataset(out).status()),
                          "two finished tasks", proc=client)
        procs[1].send_signal(signal.SIGKILL)
        procs[1].wait(timeout=10)
        _, stderr = client.communicate(timeout=TIMEOUT_S)
    finally:
        if client.poll() is None:
            client.kill()
            client.wait(timeout=10)
    assert client.returncode == 0, stderr
    assert n_at_kill < 16  # the kill came mid-study
    files = sorted((out / "results").glob("*.parquet"))
    keys = [k for f in files for k in pq.read_table(f, columns=["key"]).column("key").to_pylist()]
    assert len(keys) == 16 and len(set(keys)) == 16
    assert not list((out / "results").glob(".*.tmp"))
    assert {r["status"] for r in Dataset(out).rows()} == {"ok"}


def test_interrupted_client_resumes_only_missing_tasks(tmp_path):
    # 4-day tasks, --window 2 (at most two in flight): a task lasts longer than the test's
    # poll and signal take on a loaded machine, so the interrupt lands with work still to do.
    study = _study(tmp_path, "intr", list(range(1, 7)), ["periodic", "self-triggered"],
                   days=4)
    out, ref = tmp_path / "out", tmp_path / "ref"
    # The client starts as under a terminal, SIGINT at its default: a shell ignores SIGINT
    # for its background jobs (CI run as `... &`), and an ignored SIGINT is inherited through
    # exec; a handled one (installed here for the fork) is reset to the default there.
    prev = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        client = subprocess.Popen(_cli("run", str(study), "--out", str(out), "--workers", "2",
                                       "--window", "2", "--quiet"),
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    finally:
        signal.signal(signal.SIGINT, prev)
    try:
        wait_until(lambda: len(Dataset(out).status()) >= 2, "two finished tasks", proc=client)
        client.send_signal(signal.SIGINT)
        _, stderr = client.communicate(timeout=60)
    finally:
        if client.poll() is None:
            client.kill()
            client.wait(timeout=10)
    assert client.returncode == 130, stderr
    assert "interrupted" in stderr and "Traceback" not in stderr
    n1 = len(Dataset(out).status())
    assert 2 <= n1 < 12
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
    # The report lists the failures and is built from the rest.
    r = _run("report", str(out), "--no-figures")
    assert r.returncode == 0, r.stderr
    md = (out / "report.md").read_text()
    assert "2 tasks ok, 2 failed" in md and "alpha(5 mg/dL) = 0" in md
    assert "<table>" in (out / "report.html").read_text()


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
