"""Where tasks run: in this process, in local worker processes, or on a Dask cluster.

Tasks are plain top-level functions of picklable arguments. Results come back as they
finish, each as ``(index, value, error)``; a failing task gives its error text and does
not stop the others.
"""

from __future__ import annotations

import multiprocessing
import os
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

from tqdm import tqdm


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)


def _guarded(fn: Callable, arg: Any) -> tuple[Any, str | None]:
    try:
        return fn(arg), None
    except Exception as exc:  # recorded per task, never lost
        tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
        return None, tb


def run_tasks(fn: Callable, args: Sequence[Any], *, workers: int | None = None,
              dask: str | None = None, desc: str = "tasks",
              quiet: bool = False) -> Iterator[tuple[int, Any, str | None]]:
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
    workers = default_workers() if workers is None else int(workers)
    if workers < 1:
        raise ValueError(f"`workers` must be at least 1, got {workers}")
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
            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=min(workers, len(args)), mp_context=ctx) as pool:
                futures = {pool.submit(_guarded, fn, a): i for i, a in enumerate(args)}
                for fut in as_completed(futures):
                    bar.update()
                    try:
                        value, err = fut.result()
                    except Exception as exc:  # the worker itself died
                        value, err = None, f"{type(exc).__name__}: {exc}"
                    yield futures[fut], value, err
    finally:
        bar.close()


def _run_dask(fn: Callable, args: Sequence[Any], address: str, bar) -> Iterator:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError as exc:
        raise ValueError("`--dask` needs the dask extra: pip install 'rangescale[dask]'") from exc
    with Client(address, timeout="20s") as client:
        futures = [client.submit(_guarded, fn, a, pure=False) for a in args]
        index = {f.key: i for i, f in enumerate(futures)}
        for fut in dask_completed(futures):
            bar.update()
            try:
                value, err = fut.result()
            except Exception as exc:
                value, err = None, f"{type(exc).__name__}: {exc}"
            yield index[fut.key], value, err
