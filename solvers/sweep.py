"""Solve many (scenario, settings) pairs: serially, on a pool of worker processes, or as Ray tasks.

:func:`solve_many` is the one backend of every sweep (``python -m solvers suite``,
``scripts/reproduce_paper.py``, ``benchmarks/sweep_bench.py``). Each task runs :func:`solve_job`,
which never raises: a failed solve is an outcome like a finished one, so one failure never ends a
sweep. The outcome of a task is a dict:

* ``status``: ``"ok"`` (``result`` holds ``SolveResult.to_dict()``), ``"solver_error"`` (the solver
  refused the scenario, e.g. no feasible starting plan; ``message`` says why) or ``"error"`` (anything
  else, a dead worker included; ``message`` and, where known, ``traceback``);
* ``wall_s``: seconds the task took where it ran (absent for a dead worker);
* ``source`` (``"ok"`` only): where the result came from: ``"solved"`` (solved by this task), ``"cache"`` (the
  on-disk result cache, :func:`~solvers.result.default_cache_dir`) or ``"shipped"`` (the result shipped with a
  suite, :mod:`solvers.shipped`); see :attr:`~solvers.result.SolveResult.source`;
* ``cached`` (``"ok"`` only): whether the result was reused rather than solved (``source`` is not ``"solved"``).

A worker that dies never takes other tasks with it: the process pool is replaced and the tasks it had
not finished run again, each task it was solving alone (``_run_pool``), so only a task that kills its
own worker ends as a dead worker's ``"error"``. Ray retries a task whose worker died itself (its
``max_retries``, 3 by default) before reporting it.

``on_start`` (optional) is called once, before the first task runs, with the number of solves that run at once
(1 serially; the worker processes, at most one per task; on Ray, the CPUs of the Ray instance or cluster, at most
one per task), which is what a caller prints as its job count.

Every backend runs the same :func:`solve_job` on the same inputs, so their results are the same.
Ray is an optional dependency (``pip install -e '.[ray]'``), imported only when asked for.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import tempfile
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

from uav_secure_env import Scenario
from uav_secure_env.cluster import start_ray

from .bcd import SolverError, SolverSettings
from .result import default_cache_dir, solve

__all__ = ["Outcome", "OnDone", "OnStart", "Task", "backend_name", "solve_job", "solve_many"]

#: One unit of a sweep: an id (unique in the sweep), the scenario and the solver settings.
Task = tuple[str, Scenario, SolverSettings]
#: What became of one task (see the module docstring).
Outcome = dict[str, Any]
#: Called in the calling process as each task finishes, with its id and outcome.
OnDone = Callable[[str, Outcome], None]
#: Called in the calling process once, before the first task runs, with the number of solves that run at once.
OnStart = Callable[[int], None]

#: Most worker processes (or local Ray CPUs) a sweep starts on this machine.
MAX_JOBS = 4 * (os.cpu_count() or 1)
#: Shared pools in a row that may break before any task starts before the sweep gives the remaining tasks up.
_MAX_STALLS = 3
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
_ONE_THREAD = dict.fromkeys(_THREAD_VARS, "1")


def solve_job(scenario: Scenario, settings: SolverSettings, use_cache: bool, cache_dir: str) -> Outcome:
    """One solve, in whatever process runs it: the outcome (see the module docstring); it never raises."""
    start = time.perf_counter()
    try:
        result = solve(scenario, settings, use_cache=use_cache, cache_dir=cache_dir)
    except SolverError as exc:
        return {"status": "solver_error", "message": str(exc), "wall_s": time.perf_counter() - start}
    except Exception as exc:  # noqa: BLE001 -- reported as this task's outcome instead of ending the sweep
        return {"status": "error", "message": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(limit=3), "wall_s": time.perf_counter() - start}
    wall = time.perf_counter() - start
    return {"status": "ok", "result": result.to_dict(), "wall_s": wall, "source": result.source,
            "cached": result.source != "solved"}


def backend_name(jobs: int, use_ray: bool, n_tasks: int) -> str:
    """Which backend :func:`solve_many` uses for these arguments: ``"ray"``, ``"processes"`` or ``"serial"``."""
    if use_ray:
        return "ray"
    return "processes" if jobs > 1 and n_tasks > 1 else "serial"


def solve_many(tasks: Sequence[Task], *, jobs: int = 1, use_ray: bool = False, ray_address: str | None = None,
               use_cache: bool = True, cache_dir: str | os.PathLike | None = None,
               on_done: OnDone | None = None, on_start: OnStart | None = None) -> dict[str, Outcome]:
    """Solve every task and return its outcome by task id, in the order of ``tasks``.

    Backends (see :func:`backend_name`): with ``use_ray``, Ray tasks of one CPU each, on the cluster
    at ``ray_address`` or, when it is None, on a Ray instance started here (``num_cpus=jobs`` when
    ``jobs > 1``, else every CPU) and shut down at the end; a Ray session that was already running is
    used as it is and left running. Otherwise, with ``jobs > 1`` (and more than one task), ``jobs``
    spawned worker processes (at most one per task); else this process, one task after the other.
    Workers run one BLAS/OpenMP thread each. ``use_cache`` and ``cache_dir`` (default:
    :func:`~solvers.result.default_cache_dir`) go to :func:`~solvers.result.solve` (``use_cache=False``: every task
    solves, reading neither the cache nor the shipped suite results, and nothing is cached); on a Ray cluster,
    each node needs this package installed and uses the cache folder at that path on its own disk. ``on_start``
    gets the number of solves that run at once, once the backend is up (Ray's CPUs are known only then).

    Raises ValueError for duplicate task ids, ``jobs`` below 1 or above :data:`MAX_JOBS` (but for a Ray cluster, whose
    CPUs are its own), or ``use_ray`` without Ray installed.
    """
    ids = [tid for tid, _, _ in tasks]
    if len(set(ids)) != len(ids):
        raise ValueError(f"solve_many: task ids must be unique, got {ids}")
    if jobs < 1:
        raise ValueError(f"solve_many: jobs must be >= 1, got {jobs}")
    if jobs > MAX_JOBS and not (use_ray and ray_address):
        raise ValueError(f"--jobs: at most {MAX_JOBS} (4 per CPU of this machine) worker processes, got {jobs}: more "
                         "only share the CPUs, and each one loads the solver's libraries")
    cache = str(cache_dir if cache_dir is not None else default_cache_dir())
    outcomes: dict[str, Outcome] = {}

    def finish(tid: str, outcome: Outcome) -> None:
        outcomes[tid] = outcome
        if on_done is not None:
            on_done(tid, outcome)

    def started(workers: int) -> None:
        if on_start is not None:
            on_start(workers)

    backend = backend_name(jobs, use_ray, len(tasks))
    if backend == "ray":
        _run_ray(tasks, jobs, ray_address, use_cache, cache, finish, started)
    elif backend == "processes":
        started(min(jobs, len(tasks)))
        _run_pool(tasks, jobs, use_cache, cache, finish)
    else:
        started(1)
        for tid, scenario, settings in tasks:
            finish(tid, solve_job(scenario, settings, use_cache, cache))
    return {tid: outcomes[tid] for tid in ids}


def _dead_worker(exc: BaseException, alone: bool = False) -> Outcome:
    """The outcome of a task whose worker died (killed for memory, a crash) before it could report; ``alone``: also
    when it was solved again in a worker of its own."""
    again = " (also when it was solved again alone: the solve itself kills its worker)" if alone else ""
    return {"status": "error", "message": f"worker failed: {type(exc).__name__}: {exc}{again}"}


@contextlib.contextmanager
def _one_thread_env() -> Iterator[None]:
    """Set the BLAS/OpenMP thread variables to 1 in ``os.environ`` for the block, then restore them."""
    saved = {name: os.environ.get(name) for name in _THREAD_VARS}
    os.environ.update(_ONE_THREAD)
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def _init_worker() -> None:
    """Pool worker initializer: the one-thread variables, for anything the worker starts or loads later.

    numpy has loaded by then (unpickling this function imports the package); the spawned worker already
    inherited the variables from the parent's environment (set around the submissions).
    """
    os.environ.update(_ONE_THREAD)


def _run_pool(tasks: Sequence[Task], jobs: int, use_cache: bool, cache: str,
              finish: Callable[[str, Outcome], None], job: Callable[..., Outcome] = solve_job) -> None:
    """Solve ``tasks`` on ``jobs`` spawned worker processes (each task by ``job``), calling ``finish`` as each ends.

    A worker that dies (killed for memory, a crash) breaks the whole pool: every task without an outcome then runs
    again in a new pool, and each task that was being solved when it broke (the one that killed it, or a neighbour)
    runs once more alone, in a pool of its own: where it dies again, it is the one, and its outcome is a dead
    worker's; the others finish.
    """
    by_index = dict(enumerate(tasks))
    todo, suspects = list(by_index), []  # task indices: for the shared pool, and to run alone
    stalls = 0  # rounds in a row in which the shared pool broke before any task started
    with tempfile.TemporaryDirectory(prefix="uav-secure-env-sweep-") as marks:
        while todo or suspects:
            alone = not todo
            batch = [suspects.pop(0)] if alone else todo
            left, running = _pool_round([(i, by_index[i]) for i in batch], 1 if alone else jobs, use_cache, cache,
                                        Path(marks), finish, job)
            if alone:
                if left:  # its worker died with it alone
                    finish(by_index[batch[0]][0], _dead_worker(*left.values(), alone=True))
                continue
            stalls = stalls + 1 if left and not running and len(left) == len(batch) else 0
            if stalls == _MAX_STALLS:  # pools that break before any task starts: they cannot run here
                for i, exc in left.items():
                    finish(by_index[i][0], _dead_worker(exc))
                left = {}
            suspects += [i for i in left if i in running]
            todo = [i for i in left if i not in running]


def _pool_round(batch: list[tuple[int, Task]], jobs: int, use_cache: bool, cache: str, marks: Path,
                finish: Callable[[str, Outcome], None],
                job: Callable[..., Outcome]) -> tuple[dict[int, BaseException], set[int]]:
    """One pool over ``batch`` (index, task): ``finish`` for each task that reports; returns the tasks that did not
    (index: the pool's error) and which of them had started (their mark in ``marks`` is still there)."""
    pool = ProcessPoolExecutor(max_workers=min(jobs, len(batch)), mp_context=multiprocessing.get_context("spawn"),
                               initializer=_init_worker)
    left: dict[int, BaseException] = {}
    try:
        with _one_thread_env():  # the workers are spawned in submit and inherit it before numpy loads there
            futures = {pool.submit(_marked_job, str(marks / str(i)), job, scenario, settings, use_cache, cache):
                       (i, tid) for i, (tid, scenario, settings) in batch}
        for future in as_completed(futures):
            i, tid = futures[future]
            try:
                outcome = future.result()
            except BrokenProcessPool as exc:  # a worker died: this task runs again
                left[i] = exc
                continue
            except Exception as exc:  # noqa: BLE001 -- a result that could not come back
                outcome = _dead_worker(exc)
            finish(tid, outcome)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    running = {i for i in left if (marks / str(i)).exists()}
    for i in left:
        (marks / str(i)).unlink(missing_ok=True)
    return left, running


def _marked_job(mark: str, job: Callable[..., Outcome], scenario: Scenario, settings: SolverSettings, use_cache: bool,
                cache_dir: str) -> Outcome:
    """``job`` (:func:`solve_job`) with a mark file that exists while it runs (how a broken pool tells which tasks it
    cut)."""
    Path(mark).touch()
    try:
        return job(scenario, settings, use_cache, cache_dir)
    finally:
        Path(mark).unlink(missing_ok=True)


def ray_workers(n_tasks: int) -> int:
    """How many one-CPU Ray tasks the connected Ray instance or cluster runs at once, for ``n_tasks`` tasks: its
    CPUs (at least 1), at most ``n_tasks``."""
    import ray

    return max(min(int(ray.cluster_resources().get("CPU", 1)), n_tasks), 1)


def _run_ray(tasks: Sequence[Task], jobs: int, address: str | None, use_cache: bool, cache: str,
             finish: Callable[[str, Outcome], None], on_start: OnStart = lambda workers: None) -> None:
    """Solve ``tasks`` as Ray tasks of one CPU each, calling ``finish`` as each one ends (see solve_many)."""
    started = start_ray(address, jobs if jobs > 1 else None)  # one line, never a hang, where Ray cannot connect
    import ray

    try:
        on_start(ray_workers(len(tasks)))
        remote = ray.remote(num_cpus=1, runtime_env={"env_vars": _ONE_THREAD})(solve_job)
        pending = {remote.remote(scenario, settings, use_cache, cache): tid for tid, scenario, settings in tasks}
        while pending:
            (ref,), _ = ray.wait(list(pending), num_returns=1)
            tid = pending.pop(ref)
            try:
                outcome = ray.get(ref)
            except Exception as exc:  # noqa: BLE001 -- a worker that died (RayTaskError, WorkerCrashedError)
                outcome = _dead_worker(exc)
            finish(tid, outcome)
    finally:
        if started:
            ray.shutdown()
