"""Run a sweep: in this process, on local worker processes, or on a Dask cluster.

:func:`run_sweep` validates everything first (the spec on construction, the
scheduler address with a short connection timeout, the result file's header),
then evaluates only the points the result file does not hold yet, appending
each as it finishes. A point that fails is recorded with its reason; the sweep
goes on. Results do not depend on the executor: every point is a pure function
of its settings, evaluated by the same code in a fresh worker.

Executors:

* ``workers=1`` (and no scheduler): in this process, one point after the other;
* ``workers=None`` or ``> 1``: a :class:`concurrent.futures.ProcessPoolExecutor`
  of that many processes (default: all cores), started with ``spawn``;
* ``scheduler="tcp://host:port"``: the Dask distributed scheduler there
  (``pip install snakeocp[dask]``). Give each worker one thread
  (``--nthreads 1``): a worker process evaluates one point at a time.

At most ``2 * workers`` points are in flight, so an interrupted sweep loses at
most those.
"""

from __future__ import annotations

import os
import signal
import socket
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Callable
from urllib.parse import urlparse

from ..params import check_integer
from .evaluate import evaluate_point
from .spec import SweepSpec
from .store import SweepStore

__all__ = ["run_sweep", "SweepRun", "check_scheduler", "check_dask_scheduler", "SweepError"]


class SweepError(RuntimeError):
    """The sweep machinery (not a point) failed; finished points are kept on disk."""


@dataclass
class SweepRun:
    """What :func:`run_sweep` did.

    Attributes:
        path: the result file.
        n_points: points of the sweep.
        reused: points found in the file (not recomputed).
        computed: points computed in this call.
        failed: points recorded as failed (in the whole file).
        wall_time: seconds this call took.
        simulated_time: simulated seconds of the points computed in this call.
        executor: ``"serial"``, ``"processes"`` or ``"dask"``.
        workers: number of workers used.
        store: the result store (the records in memory; the file is closed).
        dataset: the labelled results (:func:`~snakeocp.sweeps.store.results_dataset`),
            built on first access (it imports xarray: seconds that a sweep whose
            caller reads the file, or only the counts, does not pay).
    """

    path: Path
    n_points: int
    reused: int
    computed: int
    failed: int
    wall_time: float
    simulated_time: float
    executor: str
    workers: int
    store: SweepStore = field(repr=False)

    @cached_property
    def dataset(self):
        return self.store.dataset()


def check_scheduler(address: str, timeout: float = 3.0) -> tuple[str, int]:
    """Raise ValueError unless a TCP connection to ``address`` opens within ``timeout``.

    Args:
        address: ``tcp://HOST:PORT`` (or ``HOST:PORT``) of a Dask scheduler.
        timeout: seconds to wait for the connection.

    Returns ``(host, port)``.
    """
    text = str(address).strip()
    parsed = urlparse(text if "://" in text else f"tcp://{text}")
    if parsed.scheme not in ("tcp", "tls") or not parsed.hostname or parsed.port is None:
        raise ValueError(f"scheduler address must look like tcp://HOST:PORT, got {address!r}")
    try:
        with socket.create_connection((parsed.hostname, parsed.port), timeout=timeout):
            pass
    except OSError as err:
        raise ValueError(f"the Dask scheduler at {address!r} is unreachable "
                         f"(no connection within {timeout:g} s: {err})") from None
    return parsed.hostname, parsed.port


def check_dask_scheduler(address: str, timeout: float = 3.0) -> None:
    """Raise ValueError unless a Dask scheduler at ``address`` completes the
    handshake and answers an ``identity`` request within ``timeout`` s in all (a
    listener that accepts and says nothing, an HTTP server or one that answers
    garbage is refused, instead of leaving :class:`distributed.Client` waiting).

    Args:
        address: ``tcp://HOST:PORT`` of the scheduler (reachable: see
            :func:`check_scheduler`).
        timeout: seconds for the whole exchange.
    """
    import asyncio

    from distributed.comm import connect

    async def identity():
        comm = await connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity"})
            return await comm.read()
        finally:
            comm.abort()

    answer: dict = {}

    def probe():
        try:
            answer["reply"] = asyncio.run(asyncio.wait_for(identity(), timeout))
        except BaseException as err:          # anything the peer makes the client raise
            answer["error"] = err

    thread = threading.Thread(target=probe, name="snakeocp-dask-probe", daemon=True)
    thread.start()
    thread.join(timeout)
    reply, err = answer.get("reply"), answer.get("error")
    if isinstance(reply, dict) and reply.get("type") == "Scheduler":
        return
    if not answer or isinstance(err, (TimeoutError, asyncio.TimeoutError)):
        why = "no answer to the Dask handshake"
    elif err is not None:
        why = f"{type(err).__name__}: {err}"[:200]
    else:
        why = f"it answered {str(reply)[:80]!r}"
    raise ValueError(f"the listener at {address!r} is not a Dask scheduler ({why}, "
                     f"within the connect timeout of {timeout:g} s)")


#: the most local worker processes per core (more only share the cores, at ~200 MB each)
WORKERS_PER_CORE = 4


def run_sweep(spec: SweepSpec, path, *, workers: int | None = None,
              scheduler: str | None = None, connect_timeout: float = 3.0,
              progress: Callable[[float, float], None] | None = None) -> SweepRun:
    """Evaluate every point of ``spec`` not yet in ``path``; return what was done.

    Args:
        spec: the sweep (validated on construction).
        path: the JSON-lines result file; an existing file of the same sweep is
            resumed.
        workers: local worker processes (default: all cores; 1: this process).
            With ``scheduler``, ignored (the cluster decides).
        scheduler: address of a Dask distributed scheduler.
        connect_timeout: seconds to wait for the scheduler before giving up.
        progress: ``progress(done, total)`` after each point of this call.
    """
    if not isinstance(spec, SweepSpec):
        raise TypeError("spec must be a SweepSpec")
    if workers is not None:
        check_integer("workers", workers)
    if workers is not None and (isinstance(workers, bool) or int(workers) != workers
                                or workers < 1):
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    cores = os.cpu_count() or 1
    if scheduler is None and workers is not None and workers > WORKERS_PER_CORE * cores:
        raise ValueError(f"workers must be at most {WORKERS_PER_CORE * cores} "
                         f"({WORKERS_PER_CORE} per core of this machine's {cores}), got "
                         f"{workers}: each is a Python process with CasADi (about 200 MB); "
                         "a cluster is --scheduler's")
    if scheduler is not None:
        check_scheduler(scheduler, connect_timeout)
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise ValueError("a scheduler address needs Dask: pip install "
                             "'snakeocp[dask]'") from None
        check_dask_scheduler(scheduler, connect_timeout)
    with SweepStore(path, spec) as store:      # locked until the sweep is done
        return _run_locked(spec, store, workers, scheduler, connect_timeout, progress)


def _run_locked(spec, store, workers, scheduler, connect_timeout, progress) -> SweepRun:
    """:func:`run_sweep` once the store is open (and locked)."""
    path = store.path
    todo = store.pending()
    reused = spec.n_points - len(todo)
    wall0 = time.perf_counter()
    sim = [0.0]
    done = [0]

    def record(result):
        store.append(result)
        sim[0] += result.get("simulated_time", 0.0) or 0.0
        done[0] += 1
        if progress is not None:
            progress(done[0], len(todo))

    if scheduler is not None:
        executor, n_workers = "dask", _run_dask(spec, todo, record, scheduler,
                                                connect_timeout)
    else:
        # no more workers than points; one (or no) point runs in this process
        n_workers = min(int(workers) if workers else (os.cpu_count() or 1), len(todo))
        if n_workers <= 1:
            executor, n_workers = "serial", 1
            _run_serial(spec, todo, record)
        else:
            executor = "processes"
            _run_processes(spec, todo, record, n_workers)
    failed = sum(1 for r in store.records.values() if r.get("status") != "ok")
    return SweepRun(path=Path(path), n_points=spec.n_points, reused=reused,
                    computed=done[0], failed=failed,
                    wall_time=time.perf_counter() - wall0, simulated_time=sim[0],
                    executor=executor, workers=n_workers, store=store)


def _run_serial(spec, todo, record) -> None:
    """One point after the other in this process.

    Ctrl-C inside the integrator reaches CasADi, which reports it as a failed
    solve; a SIGINT handler notes it so that the point is not recorded as failed
    and the sweep stops (and resumes later) instead.
    """
    interrupted = []

    def on_sigint(signum, frame):
        interrupted.append(signum)
        raise KeyboardInterrupt

    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, on_sigint) if main else None
    try:
        for i in todo:
            result = evaluate_point(spec.settings(i))
            if interrupted:
                raise KeyboardInterrupt
            record(result)
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)


def _warm_worker() -> None:
    """Process initializer: leave Ctrl-C to the parent (it stops the sweep and keeps
    what finished; a worker interrupted inside the integrator would instead report
    a failed point) and exit when the parent dies. Unpickling this initializer in
    the spawned worker imports this module, and with it the evaluator and the model
    code, before the first point."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = os.getppid()

    def exit_with_parent():
        # a parent killed outright (SIGKILL) cannot shut the pool down: do not linger
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=exit_with_parent, daemon=True).start()


def _run_processes(spec, todo, record, n_workers) -> None:
    import multiprocessing as mp
    from concurrent.futures.process import BrokenProcessPool

    ctx = mp.get_context("spawn")
    queue = iter(todo)
    inflight = {}
    ex = ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx,
                             initializer=_warm_worker)
    try:
        def submit_next():
            i = next(queue, None)
            if i is not None:
                inflight[ex.submit(evaluate_point, spec.settings(i))] = i

        for _ in range(2 * n_workers):
            submit_next()
        while inflight:
            finished, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
            for fut in finished:
                i = inflight.pop(fut)
                try:
                    result = fut.result()
                except BrokenProcessPool as err:
                    raise SweepError(f"a worker process died while evaluating point {i} "
                                     f"({err}); the finished points are saved, run the "
                                     "sweep again to resume") from None
                record(result)
                submit_next()
    finally:
        for fut in inflight:
            fut.cancel()
        ex.shutdown(wait=True, cancel_futures=True)


def _run_dask(spec, todo, record, address, timeout) -> int:
    from distributed import Client, as_completed

    try:
        client = Client(address, timeout=timeout)
    except (OSError, TimeoutError) as err:
        raise ValueError(f"could not connect to the Dask scheduler at {address!r}: "
                         f"{err}") from None
    try:
        n_workers = max(1, len(client.scheduler_info().get("workers", {})))
        queue = iter(todo)
        tag = spec.fingerprint()
        ac = as_completed()

        def submit_next():
            i = next(queue, None)
            if i is not None:
                ac.add(client.submit(evaluate_point, spec.settings(i), pure=False,
                                     key=f"snakeocp-sweep-{tag}-{i}-{time.time_ns()}"))

        for _ in range(2 * n_workers):
            submit_next()
        for fut in ac:
            try:
                result = fut.result()
            except Exception as err:
                raise SweepError(f"the Dask cluster failed a task ({type(err).__name__}: "
                                 f"{err}); the finished points are saved, run the sweep "
                                 "again to resume") from None
            record(result)
            submit_next()
        return n_workers
    finally:
        client.close()
