"""Plug-ins by name: detectors, hole fillers and stereo matchers.

A reference is a registered name (the built-ins below, or one an installed package
declares under the entry-point group) or ``"module:callable"``. Resolution happens when
an experiment is loaded, so a typo fails before anything is rendered.

Entry points, in an installed package's ``pyproject.toml``::

    [project.entry-points."rangescale.detectors"]
    mine = "mypkg.edges:detect"
"""

from __future__ import annotations

import difflib
import importlib
import inspect
from collections.abc import Callable
from functools import cache
from importlib import metadata

from rangescale import detectors, fill_holes, stereo_match

#: Entry-point group and built-ins of each plug-in kind.
GROUPS = {"detector": "rangescale.detectors", "fill": "rangescale.fillers",
          "matcher": "rangescale.matchers"}
BUILTINS: dict[str, dict[str, Callable]] = {
    "detector": {"constant": detectors.constant_scale, "variable": detectors.variable_scale,
                 "lindeberg": detectors.lindeberg, "classical": detectors.classical},
    # fill(range_m, valid) -> filled range; matcher(left, right, max_disparity, *, window)
    "fill": {},
    "matcher": {"rangescale": stereo_match},
}


def is_reference(text: str) -> bool:
    """Whether ``text`` has the ``module:callable`` form."""
    mod, sep, attr = text.partition(":")
    return bool(sep) and all(p.isidentifier() for p in mod.split(".")) and all(
        p.isidentifier() for p in attr.split("."))


@cache
def _entry_points(group: str) -> dict[str, metadata.EntryPoint]:
    return {ep.name: ep for ep in metadata.entry_points(group=group)}


def resolve(ref: str, kind: str = "detector") -> Callable:
    """The callable ``ref`` names, or ``ValueError`` in one line saying why not."""
    if kind not in GROUPS:
        raise ValueError(f"Unknown plug-in kind {kind!r}; choose one of {sorted(GROUPS)}")
    if not isinstance(ref, str) or not ref:
        raise ValueError(f"a {kind} reference must be a non-empty string, got {ref!r}")
    builtins = BUILTINS[kind]
    if ref in builtins:
        return builtins[ref]
    eps = _entry_points(GROUPS[kind])
    if ref in eps:
        try:
            fn = eps[ref].load()
        except Exception as exc:
            raise ValueError(f"{kind} {ref!r} (entry point {eps[ref].value}) cannot be "
                             f"loaded: {type(exc).__name__}: {exc}".splitlines()[0]) from None
    elif is_reference(ref):
        mod, _, attr = ref.partition(":")
        try:
            fn = importlib.import_module(mod)
            for part in attr.split("."):
                fn = getattr(fn, part)
        except (ImportError, AttributeError) as exc:
            raise ValueError(f"{kind} {ref!r} cannot be imported: "
                             f"{type(exc).__name__}: {exc}".splitlines()[0]) from None
    else:
        known = sorted({*builtins, *eps})
        close = difflib.get_close_matches(ref, known, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(f"Unknown {kind} {ref!r}{hint}; use one of {known} or "
                         "'module:callable'")
    if not callable(fn):
        raise ValueError(f"{kind} {ref!r} is not callable ({type(fn).__name__})")
    return fn


def source_of(fn: Callable) -> str:
    """The source text of ``fn``'s module (for cache keys of plug-in results), or ""."""
    try:
        return inspect.getsource(inspect.getmodule(fn))
    except (TypeError, OSError):
        return ""


def fill(range_m, valid, method: str):
    """Fill holes with a built-in method name (:data:`rangescale.FILL_METHODS`) or a
    plug-in ``fill(range_m, valid) -> filled`` (run in the plug-in process,
    :mod:`harness.sandbox`)."""
    from rangescale import FILL_METHODS

    if method in FILL_METHODS:
        return fill_holes(range_m, valid, method=method)
    return _external("fill", method, range_m, valid)


def match(ref: str, left, right, max_disparity: int, *, window: int):
    """Stereo disparity from the built-in matcher or a plug-in ``matcher(left, right,
    max_disparity, *, window) -> Disparity`` (run in the plug-in process)."""
    if ref in BUILTINS["matcher"]:
        return BUILTINS["matcher"][ref](left, right, max_disparity, window=window)
    return _external("matcher", ref, left, right, max_disparity, window=window)


def _external(kind: str, ref: str, *args, **kwargs):
    from harness import sandbox

    try:
        return sandbox.call(resolve(ref, kind), *args, **kwargs)
    except sandbox.PluginError as exc:
        raise ValueError(f"{kind} {ref!r} failed: {exc}") from None
