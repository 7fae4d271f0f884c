"""numpy's CPU dispatch fixed before numpy loads, so that results do not depend on the CPU.

numpy runs some functions (``sin``, ``cos``, ``exp``, ``log``, ``arctan2``, ``power`` and
others) in code it picks by the CPU at import: AVX2 (x86-64-v3) or, where the CPU has it,
AVX-512 (x86-64-v4, partly Intel's SVML), and the two round differently in the last bit.
This module turns the AVX-512 groups off through numpy's own switch,
``NPY_DISABLE_CPU_FEATURES``, when it is imported before numpy: every x86-64 CPU with AVX2
then runs the same numpy code. ``rangescale`` imports it first, so that a process whose
first numeric import is ``rangescale`` (``harness``, the test suite, the workers they
start, a script that imports rangescale before numpy) is covered; a process that imported
numpy earlier keeps numpy's own choice, which :func:`numpy_dispatch` reports.

The method's own arithmetic does not rely on this: its filters, logarithm, suppression and
thresholds are compiled loops with a fixed order of operations (:mod:`rangescale._filters`,
:mod:`rangescale._kernels`). This covers what remains in numpy: the scene generator's
geometry and textures, and the recognizer's angles.
"""

from __future__ import annotations

import os
import sys

#: numpy's names of the AVX-512 dispatch groups: numpy 2.4's, and the older ones (names a
#: numpy does not know are ignored by it).
AVX512_GROUPS = ("X86_V4", "AVX512_ICL", "AVX512_SPR", "AVX512F", "AVX512CD", "AVX512_KNL",
                 "AVX512_KNM", "AVX512_SKX", "AVX512_CLX", "AVX512_CNL", "AVX512FP16")
#: The environment variable numpy reads once, when it is imported.
NUMPY_SWITCH = "NPY_DISABLE_CPU_FEATURES"


def fix_numpy_dispatch() -> bool:
    """Add the AVX-512 groups to ``NPY_DISABLE_CPU_FEATURES`` if numpy is not imported
    yet (keeping what the variable already holds); return whether it was in time."""
    if "numpy" in sys.modules:
        return False
    have = os.environ.get(NUMPY_SWITCH, "").replace(",", " ").split()
    os.environ[NUMPY_SWITCH] = " ".join(dict.fromkeys([*have, *AVX512_GROUPS]))
    return True


#: Whether this process's numpy was imported after the switch was set.
FIXED_BEFORE_NUMPY = fix_numpy_dispatch()


def numpy_dispatch() -> dict:
    """What numpy runs here: ``avx512`` (whether any AVX-512 group is active: results may
    then differ from other machines' in the last bit) and ``fixed`` (whether this module
    set the switch before numpy was imported)."""
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as features
    except ImportError:  # numpy 1.x
        from numpy.core._multiarray_umath import __cpu_features__ as features

    return {"avx512": any(features.get(g, False) for g in AVX512_GROUPS),
            "fixed": FIXED_BEFORE_NUMPY}
