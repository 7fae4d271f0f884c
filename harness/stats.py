"""Statistics for comparing detectors on the same items (DESIGN section 9).

Pure functions on arrays: the exact McNemar test on paired binary outcomes (per object:
found or missed by two methods), the Wilson score interval for a proportion (a miss rate),
and seeded percentile bootstraps over frames for a per-frame mean (false positives per
frame) and for the mean paired change per frame between two methods.

All inputs are validated at the door; a bad argument raises ``ValueError`` or ``TypeError``
naming it. Nothing here reads files.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats

from rangescale._validate import positive

#: Default number of bootstrap resamples, and the most accepted (a documented bound: a
#: billion would ask for gigabytes of resampled means).
RESAMPLES = 10_000
MAX_RESAMPLES = 1_000_000
#: Largest number of resampled indices drawn at once (bounds the memory of a bootstrap).
_CHUNK_ELEMENTS = 1 << 22


def _count(value, name: str) -> int:
    return positive(value, name, integer=True, allow_zero=True)


def _confidence(confidence) -> float:
    c = positive(confidence, "confidence")
    if c >= 1:
        raise ValueError(f"`confidence` must be in (0, 1), got {confidence!r}")
    return c


# --- McNemar -----------------------------------------------------------------------------

@dataclass(frozen=True)
class McNemar:
    """An exact McNemar test on paired binary outcomes.

    ``b``: pairs where the first outcome holds and the second does not; ``c``: the reverse;
    ``pvalue``: the two-sided exact p-value of :func:`mcnemar_exact`.
    """

    b: int
    c: int
    pvalue: float

    @property
    def discordant(self) -> int:
        return self.b + self.c

    def to_dict(self) -> dict:
        return asdict(self)


def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value from the discordant counts.

    Parameters
    ----------
    b, c : int
        The two discordant counts of a paired 2x2 table (items where only the first method
        succeeds, items where only the second does); non-negative integers.

    Returns
    -------
    float
        The two-sided p-value, in (0, 1]; exactly 1 when ``b == c`` (also ``b = c = 0``).

    Notes
    -----
    Under the null hypothesis that both methods fail equally often, each of the ``n = b + c``
    discordant items is equally likely to fall either way, so ``b ~ Binomial(n, 1/2)``. The
    binomial law at 1/2 is symmetric, so the two-sided exact p-value (the sum of the
    probabilities of every outcome no more likely than the one seen) is::

        p = min(1, 2 * sum_{i=0}^{min(b, c)} C(n, i) / 2^n)

    the same as ``scipy.stats.binomtest(b, b + c, 0.5).pvalue``. Concordant items carry no
    information about the difference and do not enter.

    References
    ----------
    .. [1] McNemar, Q. (1947). Note on the sampling error of the difference between
           correlated proportions or percentages. Psychometrika 12(2), 153-157.
           :doi:`10.1007/BF02295996`
    .. [2] Fagerland, M. W., Lydersen, S., Laake, P. (2013). The McNemar test for binary
           matched-pairs data: mid-p and asymptotic are better than exact conditional. BMC
           Medical Research Methodology 13, 91. :doi:`10.1186/1471-2288-13-91`

    Examples
    --------
    >>> mcnemar_exact(0, 0)
    1.0
    >>> mcnemar_exact(12, 0) == 2 * 0.5 ** 12
    True
    """
    b, c = _count(b, "b"), _count(c, "c")
    n = b + c
    if n == 0:
        return 1.0
    return float(min(1.0, 2.0 * stats.binom.cdf(min(b, c), n, 0.5)))


def mcnemar_paired(first: ArrayLike, second: ArrayLike) -> McNemar:
    """Exact McNemar test of two paired boolean outcome vectors.

    Parameters
    ----------
    first, second : (N,) array_like of bool
        The outcome of each item (for instance "missed") under two methods, aligned item by
        item.

    Returns
    -------
    McNemar
        ``b = #(first & ~second)``, ``c = #(~first & second)`` and the exact two-sided
        p-value of :func:`mcnemar_exact`.
    """
    x, y = _paired_bool(first, second)
    b, c = int(np.count_nonzero(x & ~y)), int(np.count_nonzero(~x & y))
    return McNemar(b, c, mcnemar_exact(b, c))


def _paired_bool(first, second) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    out = []
    for name, v in (("first", first), ("second", second)):
        a = np.asarray(v)
        if a.dtype != bool:
            if a.dtype.kind not in "iu" or not np.isin(a, (0, 1)).all():
                raise TypeError(f"`{name}` must hold booleans (or 0/1), got dtype {a.dtype}")
            a = a.astype(bool)
        if a.ndim != 1:
            raise ValueError(f"`{name}` must be 1-dimensional, got shape {a.shape}")
        out.append(a)
    if out[0].shape != out[1].shape:
        raise ValueError(f"`first` and `second` must be paired (same length), got "
                         f"{out[0].shape[0]} and {out[1].shape[0]}")
    return out[0], out[1]


# --- Wilson ------------------------------------------------------------------------------

def wilson_interval(k: int, n: int, *, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion ``k / n``.

    Parameters
    ----------
    k : int
        Successes (for instance missed objects), ``0 <= k <= n``.
    n : int
        Trials (objects), positive.
    confidence : float, optional
        Coverage of the interval, in (0, 1).

    Returns
    -------
    (low, high) : tuple of float
        The interval, inside [0, 1]; ``low = 0`` when ``k = 0`` and ``high = 1`` when
        ``k = n``.

    Notes
    -----
    With ``p = k / n`` and ``z`` the ``1 - (1 - confidence) / 2`` quantile of the standard
    normal, the interval is the set of proportions whose score test does not reject::

        centre = (k + z^2 / 2) / (n + z^2)
        half   = z / (n + z^2) * sqrt(k (n - k) / n + z^2 / 4)
        [centre - half, centre + half]

    Unlike the Wald interval ``p +- z sqrt(p (1 - p) / n)`` it stays inside [0, 1] and keeps
    near its nominal coverage for small ``n`` and ``p`` near 0 or 1 (a miss rate of 1 in 48).
    It agrees with ``scipy.stats.binomtest(k, n).proportion_ci(method="wilson")``.

    References
    ----------
    .. [1] Wilson, E. B. (1927). Probable inference, the law of succession, and statistical
           inference. JASA 22(158), 209-212. :doi:`10.1080/01621459.1927.10502953`
    .. [2] Brown, L. D., Cai, T. T., DasGupta, A. (2001). Interval estimation for a binomial
           proportion. Statistical Science 16(2), 101-133. :doi:`10.1214/ss/1009213286`

    Examples
    --------
    >>> lo, hi = wilson_interval(0, 10)
    >>> lo, round(hi, 4)
    (0.0, 0.2775)
    """
    k, n = _count(k, "k"), positive(n, "n", integer=True)
    if k > n:
        raise ValueError(f"`k` must not exceed `n`, got {k} > {n}")
    z = float(stats.norm.ppf(0.5 + _confidence(confidence) / 2))
    z2 = z * z
    centre = (k + z2 / 2) / (n + z2)
    half = z / (n + z2) * np.sqrt(k * (n - k) / n + z2 / 4)
    # at k = 0 (k = n) the bound is 0 (1) exactly; rounding would leave 1e-17
    low = 0.0 if k == 0 else max(0.0, centre - half)
    high = 1.0 if k == n else min(1.0, centre + half)
    return float(low), float(high)


# --- bootstrap ---------------------------------------------------------------------------

@dataclass(frozen=True)
class BootstrapInterval:
    """A percentile bootstrap interval of a mean.

    ``estimate``: the mean of the data; ``low``, ``high``: the interval; ``confidence``,
    ``resamples``, ``seed``: how it was made (the same three and data give the same
    interval).
    """

    estimate: float
    low: float
    high: float
    confidence: float
    resamples: int
    seed: int

    def excludes_zero(self) -> bool:
        """Whether 0 lies outside the closed interval."""
        return self.low > 0 or self.high < 0

    def to_dict(self) -> dict:
        return asdict(self)


def _values(values, name: str) -> NDArray[np.float64]:
    a = np.asarray(values)
    if a.dtype.kind not in "biuf":
        raise TypeError(f"`{name}` must be numeric, got dtype {a.dtype}")
    a = a.astype(np.float64)
    if a.ndim != 1:
        raise ValueError(f"`{name}` must be 1-dimensional (one value per frame), got shape "
                         f"{a.shape}")
    if a.size == 0:
        raise ValueError(f"`{name}` must not be empty")
    if not np.isfinite(a).all():
        raise ValueError(f"`{name}` contains NaN or infinite values")
    return a


def bootstrap_mean(values: ArrayLike, *, resamples: int = RESAMPLES,
                   confidence: float = 0.95, seed: int = 0) -> BootstrapInterval:
    """Seeded percentile bootstrap interval for the mean of per-frame values.

    Parameters
    ----------
    values : (N,) array_like
        One finite value per frame (for instance false positives per frame).
    resamples : int, optional
        Number of bootstrap resamples (default 10,000; at most 1,000,000).
    confidence : float, optional
        Coverage of the interval, in (0, 1).
    seed : int, optional
        Seed of ``numpy.random.default_rng``; the same seed gives the same interval.

    Returns
    -------
    BootstrapInterval

    Notes
    -----
    Frames are the independent units (objects and false positives within a frame share its
    terrain, range and clutter), so whole frames are resampled:

    1. draw ``resamples`` x ``N`` frame indices uniformly with replacement;
    2. the mean of each resample, ``m*_r = (1/N) sum_i x[idx_{r,i}]``;
    3. the interval is the ``(1 - confidence) / 2`` and ``(1 + confidence) / 2`` quantiles
       of the ``m*_r`` (``numpy.quantile``, linear interpolation).

    The indices are drawn in chunks of at most 2^22, so memory stays bounded for any ``N``.
    A constant input gives the degenerate interval ``[x, x]``.

    References
    ----------
    .. [1] Efron, B., Tibshirani, R. J. (1993). An Introduction to the Bootstrap, ch. 13
           (the percentile interval). Chapman & Hall. :doi:`10.1007/978-1-4899-4541-9`

    Examples
    --------
    >>> bootstrap_mean([2, 2, 2]).low
    2.0
    """
    x = _values(values, "values")
    resamples = positive(resamples, "resamples", integer=True, maximum=MAX_RESAMPLES)
    conf = _confidence(confidence)
    seed = _count(seed, "seed")
    rng = np.random.default_rng(seed)
    n = x.size
    means = np.empty(resamples)
    step = max(1, _CHUNK_ELEMENTS // n)
    for start in range(0, resamples, step):
        stop = min(resamples, start + step)
        idx = rng.integers(0, n, size=(stop - start, n))
        means[start:stop] = x[idx].mean(axis=1)
    low, high = np.quantile(means, [(1 - conf) / 2, (1 + conf) / 2])
    return BootstrapInterval(float(x.mean()), float(low), float(high), conf, resamples, seed)


def paired_bootstrap(a: ArrayLike, b: ArrayLike, *, resamples: int = RESAMPLES,
                     confidence: float = 0.95, seed: int = 0) -> BootstrapInterval:
    """Seeded paired bootstrap interval for the mean change per frame, ``mean(b - a)``.

    Parameters
    ----------
    a, b : (N,) array_like
        Per-frame values of two methods (misses, false positives), aligned frame by frame.
    resamples, confidence, seed
        As in :func:`bootstrap_mean`.

    Returns
    -------
    BootstrapInterval
        Of the mean of ``d = b - a``; positive means ``b`` is larger.

    Notes
    -----
    Resampling frames and keeping each frame's pair together is resampling the per-frame
    differences ``d_i = b_i - a_i``, so this is :func:`bootstrap_mean` of ``d``. The pairing
    removes the frame-to-frame variation that both methods share (a hard frame is hard for
    both), which an unpaired comparison of two intervals would count twice.

    References
    ----------
    .. [1] Efron, B., Tibshirani, R. J. (1993). An Introduction to the Bootstrap.
           Chapman & Hall. :doi:`10.1007/978-1-4899-4541-9`
    .. [2] Koehn, P. (2004). Statistical significance tests for machine translation
           evaluation. Proc. EMNLP 2004, 388-395 (the paired bootstrap over test items).

    Examples
    --------
    >>> ci = paired_bootstrap([0, 1, 0, 2], [1, 2, 1, 3])
    >>> ci.estimate, ci.low, ci.high
    (1.0, 1.0, 1.0)
    """
    x, y = _values(a, "a"), _values(b, "b")
    if x.shape != y.shape:
        raise ValueError(f"`a` and `b` must be paired (one value per frame each), got "
                         f"{x.size} and {y.size} frames")
    return bootstrap_mean(y - x, resamples=resamples, confidence=confidence, seed=seed)


def selected_paired_bootstrap(reference: dict[str, ArrayLike], candidates: dict[str, dict],
                              score: dict[str, ArrayLike], *, resamples: int = RESAMPLES,
                              confidence: float = 0.95, seed: int = 0
                              ) -> tuple[str, dict[str, BootstrapInterval]]:
    """Paired bootstrap of ``reference - best`` where ``best`` is the candidate with the
    smallest total ``score``, chosen again in every resample.

    Choosing the best of several methods on the frames that then measure its difference
    to the reference favours it (the minimum of noisy totals is biased low: the winner's
    curse). Redoing the choice inside each resample carries that selection into the
    interval, so the interval is of the quantity actually reported: the reference against
    whichever candidate looks best on the data.

    Parameters
    ----------
    reference : dict of str to (N,) array_like
        Per-frame values of the reference method, one array per quantity (for instance
        ``{"misses": ..., "fp": ...}``).
    candidates : dict of str to dict of str to (N,) array_like
        The same quantities for each candidate, ``{name: {quantity: values}}``.
    score : dict of str to (N,) array_like
        Per-frame score of each candidate; the best has the smallest sum (ties: the first
        in ``candidates``' order).
    resamples, confidence, seed
        As in :func:`bootstrap_mean`; the frame indices are drawn as there, so with one
        candidate the intervals equal :func:`paired_bootstrap`'s.

    Returns
    -------
    best : str
        The candidate chosen on all frames.
    intervals : dict of str to BootstrapInterval
        Per quantity: the estimate is the mean per-frame ``reference - best`` on all
        frames, the interval the percentile interval of that mean with the choice redone
        per resample.

    Examples
    --------
    >>> best, ci = selected_paired_bootstrap(
    ...     {"misses": [1, 1, 1, 1]},
    ...     {"a": {"misses": [2, 2, 2, 2]}, "b": {"misses": [0, 0, 0, 1]}},
    ...     {"a": [2, 2, 2, 2], "b": [0, 0, 0, 1]})
    >>> best, ci["misses"].estimate
    ('b', 0.75)
    """
    names = list(candidates)
    if not names:
        raise ValueError("`candidates` must name at least one method, got none")
    if set(score) != set(names):
        raise ValueError(f"`score` must have one entry per candidate {names}, got "
                         f"{sorted(score)}")
    quantities = list(reference)
    ref = {q: _values(reference[q], f"reference[{q!r}]") for q in quantities}
    n = next(iter(ref.values())).size if ref else 0
    cand = {}
    for m in names:
        missing = [q for q in quantities if q not in candidates[m]]
        if missing:
            raise ValueError(f"candidate {m!r} lacks the quantities {missing}")
        cand[m] = np.stack([_values(candidates[m][q], f"candidates[{m!r}][{q!r}]")
                            for q in quantities])
    sc = np.stack([_values(score[m], f"score[{m!r}]") for m in names])
    r = np.stack([ref[q] for q in quantities])
    if {a.shape[-1] for a in (r, sc, *cand.values())} != {n}:
        raise ValueError("every array must hold one value per frame, the same frames")
    resamples = positive(resamples, "resamples", integer=True, maximum=MAX_RESAMPLES)
    conf = _confidence(confidence)
    seed = _count(seed, "seed")
    stack = np.stack([cand[m] for m in names])  # (candidates, quantities, N)
    best_all = int(np.argmin(sc.sum(axis=1)))
    rng = np.random.default_rng(seed)
    means = np.empty((resamples, len(quantities)))
    step = max(1, _CHUNK_ELEMENTS // max(n, 1))
    for start in range(0, resamples, step):
        stop = min(resamples, start + step)
        idx = rng.integers(0, n, size=(stop - start, n))
        best = np.argmin(sc[:, idx].sum(axis=2), axis=0)  # (chunk,), first on ties
        ref_sum = r[:, idx].sum(axis=2)  # (quantities, chunk)
        cand_sum = stack[:, :, idx].sum(axis=3)  # (candidates, quantities, chunk)
        chosen = cand_sum[best, :, np.arange(stop - start)]  # (chunk, quantities)
        means[start:stop] = (ref_sum.T - chosen) / n
    out = {}
    for j, q in enumerate(quantities):
        low, high = np.quantile(means[:, j], [(1 - conf) / 2, (1 + conf) / 2])
        estimate = float((r[j] - stack[best_all, j]).mean())
        out[q] = BootstrapInterval(estimate, float(low), float(high), conf, resamples, seed)
    return names[best_all], out
