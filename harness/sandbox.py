"""Plug-in calls in a process of their own, with a time limit.

A plug-in is a user's code: it may write into the arrays it is given, return NaN, hang,
or kill its process (``os._exit``, a segfault in native code). Run in the worker, any of
these would cost the frame's other methods (and, for a dead worker, every task in flight).
So every plug-in call (detectors, and stereo matchers and hole fillers named by
``module:callable``) goes to one helper process per worker, started on first use and kept
for the next calls: the helper imports the plug-in's module itself, gets read-only
arrays, and sends the result back. When the call raises, the error comes back as a
:class:`PluginError`; when the helper dies or the call passes its time limit, the helper
is killed and replaced, and the call fails with a :class:`PluginError` that says which.
Either way only that call is lost.

The time limit is per call, :data:`DEFAULT_TIME_LIMIT` unless :func:`time_limit` sets
another for a block of work (``harness run --time-limit``).

A daemonic process may not start children (a Dask worker is one): there the call runs in
the process itself, on the same read-only arrays, without a time limit; Dask reschedules
a task whose worker dies.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import pickle
import signal
import sys
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

#: Seconds a plug-in call may take before it is a named failure (``--time-limit``).
DEFAULT_TIME_LIMIT = 600.0
#: The longest limit accepted (a day), so that a typo cannot mean "never".
MAX_TIME_LIMIT = 86_400.0
_PR_SET_PDEATHSIG = 1

_limit = DEFAULT_TIME_LIMIT


class PluginError(RuntimeError):
    """A plug-in call failed: it raised, its process died, or it passed its time limit.
    The message is one line, without the plug-in's name (the caller names the method)."""


def check_time_limit(seconds: object, name: str = "time_limit") -> float:
    """``seconds`` as a float in (0, :data:`MAX_TIME_LIMIT`], or a ``TypeError`` /
    ``ValueError`` naming the argument."""
    from rangescale._validate import positive

    return float(positive(seconds, name, maximum=MAX_TIME_LIMIT))


@contextlib.contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """Plug-in calls inside the block may take ``seconds`` each."""
    global _limit
    old, _limit = _limit, check_time_limit(seconds)
    try:
        yield
    finally:
        _limit = old


def _readonly(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        value.flags.writeable = False
    return value


def _serve(conn) -> None:
    """The helper's loop: load the call, make it, answer; until the pipe closes."""
    try:  # die with the worker, even when it is killed and cannot clean up
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):
        pass
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    while True:
        try:
            path, blob = conn.recv()
        except (EOFError, OSError):
            return
        sys.path[:] = path  # the worker's, as it is now, before the plug-in is imported
        try:
            fn, args, kwargs = pickle.loads(blob)
            value = fn(*(_readonly(a) for a in args), **kwargs)
            conn.send(("ok", value))
        except Exception as exc:  # sent back to the worker, one line
            try:
                conn.send(("error", f"{type(exc).__name__}: {exc}".splitlines()[0]))
            except Exception:
                conn.send(("error", f"{type(exc).__name__} (its result could not be sent)"))


def _describe(exitcode: int | None) -> str:
    if exitcode is None:
        return "it did not exit"
    if exitcode < 0:
        try:
            return f"killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exit code {exitcode}"


def _here(fn: Callable, args: tuple, kwargs: dict) -> Any:
    """The call in this process (where no helper can be started), errors as in one."""
    try:
        return fn(*(_readonly(a) for a in args), **kwargs)
    except Exception as exc:
        raise PluginError(f"{type(exc).__name__}: {exc}".splitlines()[0]) from exc


class _Helper:
    """The helper process of this worker and its pipe."""

    def __init__(self) -> None:
        self.proc = None
        self.conn = None

    def _start(self) -> None:
        ctx = multiprocessing.get_context("spawn")
        parent, child = ctx.Pipe()
        self.proc = ctx.Process(target=_serve, args=(child,), daemon=True,
                                name="rangescale-plugin")
        self.proc.start()
        child.close()
        self.conn = parent

    def stop(self) -> int | None:
        """Kill the helper (if any); return its exit code."""
        proc, self.proc = self.proc, None
        if self.conn is not None:
            self.conn.close()
            self.conn = None
        if proc is None:
            return None
        if proc.is_alive():
            proc.kill()
        proc.join(5)
        return proc.exitcode

    def call(self, fn: Callable, args: tuple, kwargs: dict, limit: float) -> Any:
        if multiprocessing.current_process().daemon:
            return _here(fn, args, kwargs)
        try:  # a function travels by its module and name: the helper imports it
            blob = pickle.dumps((fn, args, kwargs))
        except Exception as exc:
            raise PluginError(f"cannot be sent to its process ({type(exc).__name__}: "
                              f"{exc}); a plug-in must be a module-level function"
                              .splitlines()[0]) from None
        if self.proc is None or not self.proc.is_alive():
            self.stop()
            self._start()
        try:
            self.conn.send((list(sys.path), blob))
        except OSError as exc:  # the helper is gone
            code = self.stop()
            raise PluginError(f"could not be called ({exc}; {_describe(code)})") from None
        if not self.conn.poll(limit):
            self.stop()
            raise PluginError(f"passed its time limit of {limit:g} s (stopped; see "
                              "--time-limit)")
        try:
            status, value = self.conn.recv()
        except (EOFError, OSError):
            code = self.stop()
            raise PluginError(f"its process died ({_describe(code)})") from None
        if status != "ok":
            raise PluginError(value)
        return value


_helper = _Helper()


def call(fn: Callable, *args: Any, **kwargs: Any) -> Any:
    """``fn(*args, **kwargs)`` in the helper process, arrays read-only; ``fn`` is a
    module-level function (it travels by name, and the helper imports its module);
    :class:`PluginError` when it raises, dies or passes the time limit."""
    return _helper.call(fn, args, kwargs, _limit)


def shutdown() -> None:
    """Stop this process's helper (it is also stopped when the process exits)."""
    _helper.stop()
