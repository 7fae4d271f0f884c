"""harness: declarative experiments, the runner, metrics, executors, caching, the CLI.

The only package that imports both :mod:`rangescale` and :mod:`scenes`. Experiments are
TOML files (``harness/experiments``); ``harness run`` executes their tasks in local
processes or on a Dask cluster, caching frames and per-task results; ``harness report``
and ``harness check`` turn results into tables and regression verdicts.
"""

# First: numpy's CPU dispatch is fixed before numpy loads (rangescale._dispatch).
from rangescale import _dispatch  # noqa: F401
