"""Running the specs of a study that are not stored yet, in parallel, and storing each as it finishes.

Backends: ``loky`` (processes of this machine; the workers watch their parent and exit when it
is gone, so a killed sweep leaves none behind, and the pool is shut down when the process exits)
and ``dask`` (a cluster; every run is a future, and a cluster that has or keeps no workers is an
error within a timeout, the finished runs kept). Only this process writes the results directory.
"""

from __future__ import annotations

import atexit
import os
import threading
import time
import warnings
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from pareto_shev.cache import code_fingerprint
from pareto_shev.errors import ConfigError, ParetoShevError
from pareto_shev.studies.results_dir import ResultsDir
from pareto_shev.studies.runner import RunSpec, execute_run

BACKENDS = ("loky", "dask")
SCHEDULER_TIMEOUT_S = 10.0
"""How long to wait for a Dask scheduler to answer and for its first worker to join."""
WORKER_LOSS_TIMEOUT_S = 30.0
"""How long a Dask sweep waits with no worker left before it stops with an error (finished runs are kept)."""
PARENT_POLL_S = 1.0

ProgressFn = Callable[[int, int, float], None]
"""Called as ``progress(done, total, eta_s)``."""


class ExecutionError(ParetoShevError):
    """The parallel backend cannot run the study (no cluster, lost workers); finished runs are stored."""


def check_jobs(jobs: int) -> int:
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs == 0 or jobs < -1:
        raise ConfigError(f"jobs: must be a positive integer or -1 (all cores), got {jobs!r}")
    return jobs


def workers(jobs: int) -> int:
    """Parallel workers that ``jobs`` means on this machine."""
    return (os.cpu_count() or 1) if jobs == -1 else jobs


# --- loky -----------------------------------------------------------------------------------------
def _watch_parent(parent: int) -> None:
    """In a worker: exit as soon as the process that started the pool is gone (killed, not only exited)."""

    def watch() -> None:
        while True:
            if os.getppid() != parent:
                os._exit(1)
            time.sleep(PARENT_POLL_S)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


_POOLS: list[Any] = []


def shutdown_workers() -> None:
    """Stop the loky workers this process started (run at exit; a sweep's workers do not outlive it)."""
    while _POOLS:
        _POOLS.pop().shutdown(wait=True, kill_workers=True)


atexit.register(shutdown_workers)


def _loky_map(specs: list[RunSpec], jobs: int) -> Iterator[tuple[dict[str, Any], bytes | None]]:
    from concurrent.futures import as_completed

    from joblib.externals.loky import get_reusable_executor

    # as joblib does: each worker's BLAS and numba get the cores left per worker (without this, two workers of
    # two BLAS threads each fight over two cores and a closed loop takes 3 to 10 times as long)
    threads = str(max(1, (os.cpu_count() or 1) // jobs))
    names = (
        "OMP_NUM_THREADS",
        "OPENBLAS_NUM_THREADS",
        "MKL_NUM_THREADS",
        "NUMBA_NUM_THREADS",
        "VECLIB_MAXIMUM_THREADS",
        "NUMEXPR_NUM_THREADS",
    )
    env = dict.fromkeys(names, threads)
    pool = get_reusable_executor(
        max_workers=jobs, timeout=60, initializer=_watch_parent, initargs=(os.getpid(),), env=env
    )
    if not any(p is pool for p in _POOLS):
        _POOLS.append(pool)
    futures = [pool.submit(execute_run, s) for s in specs]
    try:
        for fut in as_completed(futures):
            yield fut.result()
    finally:
        for fut in futures:
            fut.cancel()


# --- dask -----------------------------------------------------------------------------------------
def _dask_client(scheduler: str | None, jobs: int):
    try:
        from dask.distributed import Client
    except ImportError:
        raise ConfigError("backend dask needs the extra: pip install 'pareto-shev[dask]'") from None
    if scheduler is None:
        return Client(processes=True, n_workers=max(jobs, 1), threads_per_worker=1, dashboard_address=None)
    if not scheduler.startswith(("tcp://", "tls://", "inproc://", "ws://", "wss://", "ucx://")):
        raise ConfigError(f"scheduler: expected an address such as tcp://HOST:PORT, got {scheduler!r}")
    try:
        client = Client(scheduler, timeout=SCHEDULER_TIMEOUT_S)
    except ValueError as exc:
        raise ConfigError(f"scheduler: {scheduler!r} is not a valid address ({exc})") from None
    except (OSError, TimeoutError) as exc:
        raise ExecutionError(
            f"scheduler: no Dask scheduler answered at {scheduler} within {SCHEDULER_TIMEOUT_S:g} s "
            f"({type(exc).__name__})"
        ) from None
    return client


def _threads(client) -> int:
    return int(sum(client.nthreads().values()))


def _dask_map(specs: list[RunSpec], scheduler: str | None, jobs: int) -> Iterator[tuple[dict[str, Any], bytes | None]]:
    from dask.distributed import wait

    client = _dask_client(scheduler, jobs)
    try:
        try:
            client.wait_for_workers(1, timeout=SCHEDULER_TIMEOUT_S)
        except (TimeoutError, OSError):
            raise ExecutionError(
                f"dask: no worker joined the scheduler {scheduler or 'of the local cluster'} within "
                f"{SCHEDULER_TIMEOUT_S:g} s"
            ) from None
        threads = _threads(client)
        if threads < 2:
            warnings.warn(f"dask: the cluster has {threads} worker thread: the runs go one at a time", stacklevel=2)
        pending = {client.submit(execute_run, s, pure=False, key=f"run-{s.run_id}-{time.time_ns()}") for s in specs}
        no_worker_since: float | None = None
        while pending:
            try:
                done, pending = wait(pending, timeout=1.0, return_when="FIRST_COMPLETED")
            except TimeoutError:  # Dask raises, rather than returning nothing done
                done = set()
            for fut in done:
                try:
                    yield fut.result()
                except Exception as exc:  # noqa: BLE001 - the worker process died under the run
                    lost = f"{type(exc).__name__}: {exc}"
                    raise ExecutionError(f"dask: a run was lost with its worker ({lost})") from None
            if done or _threads(client) > 0:
                no_worker_since = None
            elif no_worker_since is None:
                no_worker_since = time.monotonic()
            elif time.monotonic() - no_worker_since > WORKER_LOSS_TIMEOUT_S:
                raise ExecutionError(
                    f"dask: every worker left the cluster and none came back within {WORKER_LOSS_TIMEOUT_S:g} s; "
                    f"{len(pending)} runs not done (the finished ones are stored: run again to resume)"
                )
    finally:
        client.close()


class RunExecutor:
    """Runs specs not yet stored in a results directory, in parallel, and stores each as it finishes.

    Parameters
    ----------
    results : the results directory.
    jobs : parallel workers (-1 = all cores).
    backend : "loky" (local processes) or "dask" (``scheduler`` address, or a local cluster).
    progress : called as ``progress(done, total, eta_s)`` after each run of a batch.
    retry_failed : run again the runs recorded as failed.

    Attributes
    ----------
    ran : closed loops run by this executor.
    reused : specs found stored (by this code) and not run again.
    ignored_other_code : specs whose case is stored, but by other code (so it was run again).
    rerun_damaged : specs whose stored record or trajectory was damaged (so it was run again).
    """

    def __init__(
        self,
        results: ResultsDir,
        *,
        jobs: int = -1,
        backend: str = "loky",
        scheduler: str | None = None,
        progress: ProgressFn | None = None,
        retry_failed: bool = False,
    ) -> None:
        if backend not in BACKENDS:
            raise ConfigError(f"backend: must be one of {', '.join(BACKENDS)}, got {backend!r}")
        if backend == "loky" and scheduler:
            raise ConfigError("scheduler: only used with --backend dask")
        self.results = results
        self.jobs = check_jobs(jobs)
        self.backend = backend
        self.scheduler = scheduler
        self.progress = progress
        self.retry_failed = retry_failed
        self.records: dict[str, dict[str, Any]] = {}
        self.ran = 0
        self.reused = 0
        self.ignored_other_code = 0
        self.rerun_damaged = 0
        self._other_code: set[str] | None = None

    @property
    def workers(self) -> int:
        return workers(self.jobs)

    def _done(self, spec: RunSpec) -> dict[str, Any] | None:
        rec = self.results.load_record(spec.run_id)
        if rec is not None and (rec["group"], rec["cycle"]) != (spec.group, spec.cycle):
            self.results.damaged[spec.run_id] = (
                f"it is of group {rec['group']} on {rec['cycle']}, not of group {spec.group} on {spec.cycle}"
            )
            return None
        if rec is not None and rec.get("status") == "failed" and self.retry_failed:
            return None
        return rec

    def _stored_by_other_code(self) -> set[str]:
        """Cases with a record in the directory made by other code (read once)."""
        if self._other_code is None:
            mine = code_fingerprint()
            self._other_code = {
                str(r["case_id"]) for r in self.results.stored_records() if "case_id" in r and r.get("code") != mine
            }
        return self._other_code

    def execute(self, specs: Iterable[RunSpec]) -> list[dict[str, Any]]:
        """Run what is missing of ``specs``; returns the records of all of them, in order."""
        specs = list(specs)
        todo: list[RunSpec] = []
        queued: set[str] = set()
        for spec in specs:
            if spec.run_id in self.records or spec.run_id in queued:
                continue
            done = self._done(spec)
            if done is not None:
                self.records[spec.run_id] = done
                self.reused += 1
                continue
            queued.add(spec.run_id)
            todo.append(spec)
            if spec.run_id in self.results.damaged:
                self.rerun_damaged += 1
            elif spec.case_id in self._stored_by_other_code():
                self.ignored_other_code += 1
        if todo:
            started = time.perf_counter()
            total = len(todo)
            for i, (record, traj) in enumerate(self._map(todo), start=1):
                self.results.store(record, traj)
                self.records[record["run_id"]] = record
                self.ran += 1
                if self.progress is not None:
                    elapsed = time.perf_counter() - started
                    self.progress(i, total, elapsed / i * (total - i))
        return [self.records[s.run_id] for s in specs]

    def _map(self, specs: list[RunSpec]) -> Iterable[tuple[dict[str, Any], bytes | None]]:
        if self.backend == "dask":
            return _dask_map(specs, self.scheduler, self.jobs)
        if self.jobs == 1:
            return (execute_run(s) for s in specs)
        return _loky_map(specs, self.workers)
