"""One checklist of bad inputs per kind of argument, as kornia's ``BaseTester`` does.

Each generator takes a ``call`` that places the bad value into a function call and
yields ``(id, thunk, exception, match)`` tuples: running ``thunk()`` must raise
``exception`` with a message matching ``match`` (the argument's name). The test module
turns them into ``pytest.param`` cases.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np

Case = tuple[str, Callable[[], object], type[Exception], str]


def _case(prefix: str, what: str, call: Callable, value, exc, match) -> Case:
    return (f"{prefix}-{what}", lambda: call(value), exc, match)


def image_cases(prefix: str, name: str, call: Callable, shape=(16, 16)) -> Iterator[Case]:
    """Bad ``(H, W)`` images: wrong dtype, ndim, emptiness and non-finite values."""
    good = np.zeros(shape, np.float32)
    nan = good.copy()
    nan[1, 1] = np.nan
    inf = good.copy()
    inf[0, 0] = np.inf
    ninf = good.copy()
    ninf[-1, -1] = -np.inf
    bad = [
        ("type-str", "not an image", TypeError),
        ("type-None", None, TypeError),
        ("type-strarray", np.full(shape, "a"), TypeError),
        ("type-object", np.empty(shape, object), TypeError),
        ("type-complex", good.astype(np.complex64), TypeError),
        ("type-int64", good.astype(np.int64), TypeError),
        ("shape-1d", good.ravel(), ValueError),
        ("shape-3d", np.zeros(shape + (3,), np.float32), ValueError),
        ("shape-0d", np.float32(0.5), ValueError),
        ("shape-empty", np.zeros((0, shape[1]), np.float32), ValueError),
        ("nan", nan, ValueError),
        ("inf", inf, ValueError),
        ("-inf", ninf, ValueError),
    ]
    for what, value, exc in bad:
        yield _case(prefix, f"{name}-{what}", call, value, exc, name)


def scalar_cases(prefix: str, name: str, call: Callable, *, integer: bool = False,
                 allow_zero: bool = False, too_big=None,
                 skip: tuple[str, ...] = ()) -> Iterator[Case]:
    """Bad positive scalars (the rules of ``rangescale._validate.positive``); ``skip``
    names cases that are valid for this argument (``"type-None"`` for an optional one)."""
    bad = [
        ("type-str", "1", TypeError),
        ("type-None", None, TypeError),
        ("type-list", [1], TypeError),
        ("type-complex", 1 + 1j, TypeError),
        ("type-bool", True, TypeError),
        ("nan", float("nan"), ValueError),
        ("inf", float("inf"), ValueError),
        ("-inf", float("-inf"), ValueError),
        ("negative", -1, ValueError),
    ]
    if not allow_zero:
        bad.append(("zero", 0, ValueError))
    if integer:
        bad.append(("type-fraction", 2.5, TypeError))
    if too_big is not None:
        bad.append(("huge", too_big, ValueError))
    for what, value, exc in bad:
        if what not in skip:
            yield _case(prefix, f"{name}-{what}", call, value, exc, name)
