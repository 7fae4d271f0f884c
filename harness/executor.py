"""Where tasks run: in this process, in local worker processes, or on a Dask cluster.

Tasks are plain top-level functions of picklable arguments. Results come back as they
finish, each as ``(index, value, error)``; a failing task gives a :class:`TaskError` and
does not stop the others. When the consumer stops early (it closes the generator, or a
signal interrupts it), the workers are stopped with it: no process outlives the run.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass
from typing import Any

from tqdm import tqdm

#: Linux prctl option: the signal a process gets when its parent dies.
_PR_SET_PDEATHSIG = 1


@dataclass(frozen=True)
class TaskError:
    """Why a task failed: the exception's type and message and the last traceback lines."""

    type: str
    message: str
    traceback: str = ""

    def line(self) -> str:
        return f"{self.type}: {self.message}".splitlines()[0]

    def as_dict(self) -> dict:
        return asdict(self)


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)


def _guarded(fn: Callable, arg: Any) -> tuple[Any, TaskError | None]:
    try:
        return fn(arg), None
    except Exception as exc:  # recorded per task, never lost
        tail = "".join(traceback.format_exception(exc)[-6:]).rstrip()
        return None, TaskError(type(exc).__name__, str(exc), tail)


def _worker_init() -> None:
    # Die with the parent, even when it is killed with SIGKILL and cannot clean up.
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):
        pass
    # Ctrl-C goes to the whole process group; the parent decides, workers don't crash.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started and terminate the workers at once."""
    # The executor has no public way to stop running work; its process table is the
    # documented-by-use way to reach the workers.
    processes = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        if p.is_alive():
            p.terminate()
    for p in processes:
        p.join(timeout=5)
        if p.is_alive():
            p.kill()


def run_tasks(fn: Callable, args: Sequence[Any], *, workers: int | None = None,
              dask: str | None = None, desc: str = "tasks",
              quiet: bool = False) -> Iterator[tuple[int, Any, TaskError | None]]:
    """Run ``fn(arg)`` for every ``arg``; yield ``(index, result, error)`` as tasks finish.

    Parameters
    ----------
    workers : int, optional
        Local worker processes (default: the number of cores). ``1`` runs in this process.
        Workers are started with ``spawn``, so each imports pyrender itself and opens its
        own GL context (a forked GL context is not safe).
    dask : str, optional
        Address of a Dask distributed scheduler (``tcp://host:8786``); tasks then run on
        its workers instead.
    """
    if isinstance(workers, bool) or (workers is not None and not isinstance(workers, int)):
        raise TypeError(f"`workers` must be an integer, got {workers!r}")
    workers = default_workers() if workers is None else workers
    if workers < 1:
        raise ValueError(f"`workers` must be at least 1, got {workers}")
    if dask:
        _probe(dask)
    bar = tqdm(total=len(args), desc=desc, disable=quiet or not args, leave=False)
    try:
        if dask:
            yield from _run_dask(fn, args, dask, bar)
        elif workers == 1 or len(args) <= 1:
            for i, a in enumerate(args):
                value, err = _guarded(fn, a)
                bar.update()
                yield i, value, err
        else:
            yield from _run_local(fn, args, min(workers, len(args)), bar)
    finally:
        bar.close()


def _new_pool(workers: int) -> ProcessPoolExecutor:
    ctx = multiprocessing.get_context("spawn")
    return ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init)


def _workers(pool: ProcessPoolExecutor) -> list:
    # As in _stop_pool: the executor's process table is the way to reach its workers.
    return list(getattr(pool, "_processes", {}).values())


def _dead_worker(procs: list) -> str:
    """How a dead worker ended (its exit code or signal), as far as it is known."""
    deadline = time.monotonic() + 2.0  # the broken pool's workers are on their way out
    for p in procs:
        p.join(max(0.0, deadline - time.monotonic()))
        # The executor's own thread may reap it first; its exit code then shows shortly.
        while p.exitcode is None and time.monotonic() < deadline:
            time.sleep(0.01)
        code = p.exitcode
        if code not in (None, 0):
            if code < 0:
                try:
                    return f"killed by {signal.Signals(-code).name}"
                except ValueError:
                    return f"killed by signal {-code}"
            return f"exit code {code}"
    return "how is not known"


def _run_local(fn: Callable, args: Sequence[Any], workers: int, bar) -> Iterator:
    """Tasks on a pool of ``workers`` processes, at most ``workers`` in flight.

    A worker that dies (a segfault, the out-of-memory killer) breaks the whole pool and
    every task in flight with it. Those tasks are then run again one at a time on a new
    pool, so that the one that kills its worker is the only one lost (a ``WorkerDied``
    error naming how it died) and the others finish; the rest continue as before.
    """
    pool = _new_pool(workers)
    queue = deque(range(len(args)))
    suspects: deque[int] = deque()
    inflight: dict = {}
    finished = False
    try:
        while queue or suspects or inflight:
            if suspects and not inflight:
                i = suspects.popleft()
                inflight[pool.submit(_guarded, fn, args[i])] = i
            elif not suspects:
                while queue and len(inflight) < workers:
                    i = queue.popleft()
                    inflight[pool.submit(_guarded, fn, args[i])] = i
            alone = len(inflight) == 1  # a break now can only be this task's doing
            procs = _workers(pool)  # the table is emptied when the pool breaks
            done, _ = wait(inflight, return_when=FIRST_COMPLETED)
            broken = False
            for fut in done:
                i = inflight.pop(fut)
                try:
                    value, err = fut.result()
                except BrokenProcessPool:
                    broken = True
                    if alone:
                        bar.update()
                        yield i, None, TaskError(
                            "WorkerDied", f"the worker process died running this task "
                                          f"({_dead_worker(procs)}); the other tasks are kept")
                    else:
                        suspects.append(i)
                    continue
                except Exception as exc:
                    value, err = None, TaskError(type(exc).__name__, str(exc))
                bar.update()
                yield i, value, err
            if broken:
                suspects.extend(inflight.values())  # in flight when the pool broke
                inflight.clear()
                _stop_pool(pool)
                pool = _new_pool(workers)
        finished = True
    finally:
        if finished:
            pool.shutdown(wait=True)
        else:  # the consumer stopped early, or a signal arrived
            _stop_pool(pool)


def _probe(address: str, timeout: float = 3.0) -> None:
    """Fail in seconds, not after the client's 20 s of retries, when nothing listens."""
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    if parts.scheme not in ("tcp", "tls") or not parts.hostname:
        return  # other transports (inproc, ucx): leave it to the client
    try:
        socket.create_connection((parts.hostname, parts.port or 8786), timeout=timeout).close()
    except OSError as exc:
        raise ValueError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from None


def _run_dask(fn: Callable, args: Sequence[Any], address: str, bar) -> Iterator:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError as exc:
        raise ValueError("`--dask` needs the dask extra: pip install 'rangescale[dask]'") from exc
    try:
        client = Client(address, timeout="20s")
    except (OSError, TimeoutError) as exc:
        raise ValueError(f"cannot reach the Dask scheduler at {address!r}: "
                         f"{type(exc).__name__}: {exc}".splitlines()[0]) from None
    with client:
        futures = [client.submit(_guarded, fn, a, pure=False) for a in args]
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for fut in dask_completed(futures):
                bar.update()
                try:
                    value, err = fut.result()
                except Exception as exc:
                    value, err = None, TaskError(type(exc).__name__, str(exc))
                yield index[fut.key], value, err
        finally:
            client.cancel([f for f in futures if not f.done()])
