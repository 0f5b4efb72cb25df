"""The study engine: tasks run on Dask (``dask.distributed``), results come back to the client.

* :func:`aps_study.client.open_client`: an embedded ``LocalCluster`` (one single-threaded
  worker process per core, no dashboard unless asked) or, with
  ``scheduler="tcp://HOST:PORT"``, an existing Dask cluster (its workers need this project
  installed; nothing else is shared).
* :func:`run_study`: submits the tasks not yet in the dataset, at most ``window`` in flight
  (so an interrupted study loses at most those), writes each finished task's row as it comes
  back, retries a task that raised up to ``retries`` times and then records it as failed;
  one bad task never stops the study. A worker that dies is Dask's business: the scheduler
  reruns its tasks elsewhere.
* :func:`aps_study.client.map_local`: the same engine for the front ends that want plain
  results back (``aps-cohort`` and the flag form of ``aps-study``).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

from .spec import Study
from .store import Dataset, task_columns


@dataclass
class Outcome:
    """What a :func:`run_study` call did."""

    total: int
    skipped: int
    done: int
    failed: int
    interrupted: bool
    wall_s: float
    task_wall_s: float  # sum of the tasks' own wall times on the workers


def _error(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}".splitlines()[0][:500]


def run_study(study: Study, data: Dataset, client, retries: int = 2,
              window: int | None = None, progress: bool = True,
              execute: Callable[[dict], dict] | None = None) -> Outcome:
    """Run the study's tasks that have no successful row in ``data`` yet."""
    from distributed import as_completed

    from .tasks import execute as run_task

    fn = execute or run_task
    data.create()
    status = data.status()
    todo = [t for t in study.tasks if status.get(t["key"]) != "ok"]
    skipped = len(study.tasks) - len(todo)
    t0 = time.monotonic()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(study.tasks), initial=skipped, desc=study.name, unit="task",
                   file=sys.stderr, mininterval=0.5, dynamic_ncols=True)
    done = failed = 0
    task_wall = 0.0
    attempts: dict[str, int] = {}
    pending = list(reversed(todo))  # pop() from the end: tasks start in grid order
    by_future: dict = {}
    ac = as_completed()
    interrupted = False

    def submit_more() -> None:
        limit = window or max(2, 2 * sum(client.nthreads().values()))
        while pending and len(by_future) < limit:
            task = pending.pop()
            n = attempts.get(task["key"], 0) + 1
            attempts[task["key"]] = n
            f = client.submit(fn, task, key=f"aps-task-{task['key']}-{n}", pure=False)
            by_future[f] = task
            ac.add(f)

    try:
        submit_more()
        for f in ac:
            task = by_future.pop(f)
            key = task["key"]
            cols = task_columns(task, study.name)
            try:
                res = f.result()
                if res["code_version"] != task["code_version"]:
                    raise RuntimeError(f"worker {res['worker']} runs code version "
                                       f"{res['code_version']}, the client "
                                       f"{task['code_version']}: install the same code")
            except Exception as exc:  # noqa: BLE001 - any task error is recorded, not fatal
                f.release()
                if attempts[key] <= retries:
                    pending.append(task)  # retried next, before new tasks
                else:
                    failed += 1
                    data.write({**cols, "status": "failed", "error": _error(exc),
                                "attempts": attempts[key], "run_wall_s": None,
                                "run_worker": None})
                    if bar is not None:
                        bar.update(1)
                        bar.set_postfix(done=skipped + done, failed=failed)
                submit_more()
                continue
            f.release()
            task_wall += res["wall_s"]
            data.write({**cols, **res["row"], "status": "ok", "error": None,
                        "attempts": attempts[key], "run_wall_s": res["wall_s"],
                        "run_worker": res["worker"], "run_started": res["started"],
                        "run_finished": res["finished"]}, res["trace"])
            done += 1
            if bar is not None:
                bar.update(1)
                bar.set_postfix(done=skipped + done, failed=failed)
            submit_more()
    except KeyboardInterrupt:
        interrupted = True
        for f in list(by_future):
            f.cancel()
    finally:
        if bar is not None:
            bar.close()
    return Outcome(len(study.tasks), skipped, done, failed, interrupted,
                   time.monotonic() - t0, task_wall)
