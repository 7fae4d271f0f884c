"""Compiled separable correlation, the 5-point Laplacian and the gradient norm, in float32.

These replace ``cv2.sepFilter2D``, ``cv2.GaussianBlur``, ``cv2.Laplacian`` and
``cv2.magnitude``, whose bits depend on the CPU: OpenCV dispatches them to AVX2 or AVX-512
code that fuses multiplies and adds where its SSE code does not, and hands some to IPP,
whose result also depends on the arrays' alignment in memory (``cv2.magnitude`` of the
same input gave two answers on one machine, by where the output happened to lie). Here
every output value is the same sequence of IEEE operations on every CPU: products and
sums in a fixed order, each fused multiply-add an explicit, correctly rounded
``llvm.fma.f32``, and no ``fastmath`` (which would let the compiler reorder sums by the
vector width). The loops still vectorise: the innermost loop runs along an image row, so
that each vector lane does one pixel's arithmetic.

Correlation (not convolution: kernels are not flipped), as ``cv2.sepFilter2D`` and
``scipy.ndimage.correlate1d`` do. Border codes are OpenCV's: 0 constant (zero),
1 replicate, 2 reflect (``cba|abc``), 4 reflect-101 (``cb|abc``).
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

from rangescale._kernels import _fma

_JIT = {"cache": True, "nogil": True}

#: Kernel symmetries: ``k[r + t]`` equal to, or minus, ``k[r - t]`` lets one product
#: serve both taps.
GENERAL, SYMMETRIC, ANTISYMMETRIC = 0, 1, -1


def symmetry(k: NDArray[np.float32]) -> int:
    """:data:`SYMMETRIC`, :data:`ANTISYMMETRIC` or :data:`GENERAL` for an odd-length
    kernel, exactly (float32 equality)."""
    if k.size % 2 and np.array_equal(k, k[::-1]):
        return SYMMETRIC
    if k.size % 2 and np.array_equal(k, -k[::-1]):
        return ANTISYMMETRIC
    return GENERAL


@numba.njit(inline="always")
def _source(p, n, border):
    """Index of the sample that position ``p`` of a line of ``n`` reads (-1: zero)."""
    if 0 <= p < n:
        return p
    if border == 0:
        return -1
    if border == 1 or n == 1:
        return 0 if p < 0 else n - 1
    # Reflections repeat for kernels wider than the line (OpenCV's borderInterpolate).
    while p < 0 or p >= n:
        if border == 2:
            p = -p - 1 if p < 0 else 2 * n - p - 1
        else:
            p = -p if p < 0 else 2 * n - p - 2
    return p


@numba.njit(inline="always")
def _line(k, sym, buf, out):
    """``out[j] = sum_t k[t] buf[j + t]``: the centre tap first, then the pairs
    ``t = r +- s`` for ``s = 1 .. r`` (their sum or difference times ``k[r + s]`` when
    the kernel is (anti)symmetric), each step one FMA. ``buf`` holds the padded line.
    The taps are read through slices, so that every index is a loop counter from 0 and
    numba needs no negative-index test (which would stop the loads vectorising)."""
    r = k.size // 2
    w = out.size
    mid = buf[r:r + w]
    kc = k[r]
    for j in range(w):
        out[j] = kc * mid[j]
    for s in range(1, r + 1):
        right = buf[r + s:r + s + w]
        left = buf[r - s:r - s + w]
        ka = k[r + s]
        if sym == 1:
            for j in range(w):
                out[j] = _fma(ka, right[j] + left[j], out[j])
        elif sym == -1:
            for j in range(w):
                out[j] = _fma(ka, right[j] - left[j], out[j])
        else:
            kb = k[r - s]
            for j in range(w):
                out[j] = _fma(kb, left[j], _fma(ka, right[j], out[j]))


@numba.njit(inline="always")
def _pad_row(row, cols, r, buf):
    """``buf[p] = row[cols[p]]`` (0 where ``cols[p]`` is -1): the row with ``r`` samples
    of border on each side; the inside is a plain copy."""
    w = row.size
    n = buf.size
    for p in range(r):
        c = cols[p]
        buf[p] = row[c] if c >= 0 else np.float32(0.0)
    inner = buf[r:r + w]
    for j in range(w):
        inner[j] = row[j]
    for p in range(r + w, n):
        c = cols[p]
        buf[p] = row[c] if c >= 0 else np.float32(0.0)


@numba.njit(**_JIT)
def sep_filter(src, kx, sx, ky, sy, border, tmp, out):  # pragma: no cover - compiled
    """``out`` = ``src`` (H, W) correlated along rows with ``kx`` and then along columns
    with ``ky`` (odd lengths; ``sx``/``sy`` their :func:`symmetry`). ``tmp`` (H, W) float32
    is scratch; ``out`` may not alias ``src``."""
    h, w = src.shape
    rx = kx.size // 2
    ry = ky.size // 2
    buf = np.empty(w + 2 * rx, np.float32)
    cols = np.empty(w + 2 * rx, np.int64)
    for p in range(w + 2 * rx):
        cols[p] = _source(p - rx, w, border)
    for i in range(h):
        _pad_row(src[i], cols, rx, buf)
        _line(kx, sx, buf, tmp[i])
    zero = np.zeros(w, np.float32)
    kc = ky[ry]
    for i in range(h):
        o = out[i]
        mid = tmp[i]
        for j in range(w):
            o[j] = kc * mid[j]
        for s in range(1, ry + 1):
            a = _source(i + s, h, border)
            b = _source(i - s, h, border)
            below = tmp[a] if a >= 0 else zero
            above = tmp[b] if b >= 0 else zero
            ka = ky[ry + s]
            kb = ky[ry - s]
            if sy == 1:
                for j in range(w):
                    o[j] = _fma(ka, below[j] + above[j], o[j])
            elif sy == -1:
                for j in range(w):
                    o[j] = _fma(ka, below[j] - above[j], o[j])
            else:
                for j in range(w):
                    o[j] = _fma(kb, above[j], _fma(ka, below[j], o[j]))


@numba.njit(**_JIT)
def sep_gradient(src, g, dg, border, tg, tdg, gx, gy):  # pragma: no cover - compiled
    """``gx`` = ``sep_filter(src, dg, ANTISYMMETRIC, g, SYMMETRIC)`` and ``gy`` =
    ``sep_filter(src, g, SYMMETRIC, dg, ANTISYMMETRIC)`` in one pass of each direction,
    bit for bit: each padded row is read once for both row kernels, each output row of
    both in one sweep, every value by the same operations in the same order. ``g`` and
    ``dg`` (one odd length) must be exactly symmetric and antisymmetric; ``tg``, ``tdg``
    (H, W) float32 are scratch."""
    h, w = src.shape
    r = g.size // 2
    buf = np.empty(w + 2 * r, np.float32)
    cols = np.empty(w + 2 * r, np.int64)
    for p in range(w + 2 * r):
        cols[p] = _source(p - r, w, border)
    gc = g[r]
    dc = dg[r]
    for i in range(h):
        _pad_row(src[i], cols, r, buf)
        og = tg[i]
        od = tdg[i]
        mid = buf[r:r + w]
        for j in range(w):
            og[j] = gc * mid[j]
            od[j] = dc * mid[j]
        for s in range(1, r + 1):
            right = buf[r + s:r + s + w]
            left = buf[r - s:r - s + w]
            kg = g[r + s]
            kd = dg[r + s]
            for j in range(w):
                og[j] = _fma(kg, right[j] + left[j], og[j])
                od[j] = _fma(kd, right[j] - left[j], od[j])
    zero = np.zeros(w, np.float32)
    for i in range(h):
        ox = gx[i]
        oy = gy[i]
        md = tdg[i]
        mg = tg[i]
        for j in range(w):
            ox[j] = gc * md[j]
            oy[j] = dc * mg[j]
        for s in range(1, r + 1):
            a = _source(i + s, h, border)
            b = _source(i - s, h, border)
            d_below = tdg[a] if a >= 0 else zero
            d_above = tdg[b] if b >= 0 else zero
            g_below = tg[a] if a >= 0 else zero
            g_above = tg[b] if b >= 0 else zero
            kg = g[r + s]
            kd = dg[r + s]
            for j in range(w):
                ox[j] = _fma(kg, d_below[j] + d_above[j], ox[j])
                oy[j] = _fma(kd, g_below[j] - g_above[j], oy[j])


@numba.njit(**_JIT)
def laplacian(src, out):  # pragma: no cover - compiled
    """``out = (up + down) + (left + right) - 4 centre``, the border replicated."""
    h, w = src.shape
    four = np.float32(4.0)
    for i in range(h):
        up = src[max(i - 1, 0)]
        mid = src[i]
        dn = src[min(i + 1, h - 1)]
        o = out[i]
        for j in range(w):
            left = mid[max(j - 1, 0)]
            right = mid[min(j + 1, w - 1)]
            o[j] = ((up[j] + dn[j]) + (left + right)) - four * mid[j]


@numba.njit(**_JIT)
def hypot(gx, gy, out):  # pragma: no cover - compiled
    """``out = sqrt(gx * gx + gy * gy)`` in float32, two products and one sum rounded
    apart (not fused), element by element; ``out`` may be ``gx`` or ``gy``."""
    a = gx.reshape(-1)
    b = gy.reshape(-1)
    o = out.reshape(-1)
    for p in range(o.size):
        x = a[p]
        y = b[p]
        o[p] = np.sqrt(x * x + y * y)


# --- reduced grids: a wide Gaussian's responses from every h-th pixel ---------------------

@numba.njit(**_JIT)
def decimate(src, g, h, a0, b0, border, column, phases, out):  # pragma: no cover - compiled
    """``out[a, b]`` = ``src`` correlated with ``g`` along columns and rows (symmetric,
    odd length, radius ``r``), at the pixel ``(h (a0 + a), h (b0 + b))``: every h-th
    pixel of every h-th row of the filtered image, ``out`` (NA, NB) float32. Positions
    outside the image read it through ``border`` as :func:`sep_filter` does.

    Per output row, the column pass gives the smoothed row at every column (``column``,
    (W,) float32 scratch); it is split into its ``h`` phases (``phases``,
    (h, NB + 2 ceil(r / h)) float32 scratch) with the border rule, so that the row pass's
    taps, ``h`` apart, each read a contiguous run. Each pass is :func:`sep_filter`'s
    arithmetic: the centre tap, then ``k[r + s] (a + b)`` by FMA for ``s = 1 .. r``.
    """
    hh, w = src.shape
    r = g.size // 2
    na, nb = out.shape
    qlo = -((r + h - 1) // h)  # floor(-r / h): the leftmost tap's offset in nodes
    ne = nb + r // h - qlo
    kc = g[r]
    zero = np.zeros(w, np.float32)
    cols = np.empty((h, ne), np.int64)
    for e in range(h):
        for m in range(ne):
            cols[e, m] = _source(h * (b0 + qlo + m) + e, w, border)
    for a in range(na):
        y = h * (a0 + a)
        c = _source(y, hh, border)
        mid = src[c] if c >= 0 else zero
        for j in range(w):
            column[j] = kc * mid[j]
        for s in range(1, r + 1):
            i = _source(y + s, hh, border)
            k = _source(y - s, hh, border)
            below = src[i] if i >= 0 else zero
            above = src[k] if k >= 0 else zero
            ks = g[r + s]
            for j in range(w):
                column[j] = _fma(ks, below[j] + above[j], column[j])
        for e in range(h):
            pe = phases[e]
            ce = cols[e]
            for m in range(ne):
                c = ce[m]
                pe[m] = column[c] if c >= 0 else np.float32(0.0)
        o = out[a]
        centre = phases[0, -qlo:-qlo + nb]
        for j in range(nb):
            o[j] = kc * centre[j]
        for s in range(1, r + 1):
            qr = s // h
            ql = -((s + h - 1) // h)
            right = phases[s - h * qr, qr - qlo:qr - qlo + nb]
            left = phases[-s - h * ql, ql - qlo:ql - qlo + nb]
            ks = g[r + s]
            for j in range(nb):
                o[j] = _fma(ks, right[j] + left[j], o[j])


@numba.njit(**_JIT)
def upsample_columns(c, i0, j0, weights, out, acc):  # pragma: no cover - compiled
    """``out[a, x] = sum_k weights[x % h, k] c[i0 + a, j0 + x // h + k]`` for every row
    ``a`` of ``out`` (NA, W) and ``x < W`` (``h`` = ``weights.shape[0]``): a row of
    spline coefficients at every h-th column evaluated at every column. The sum runs
    from ``k = 0`` by FMA, phase by phase into ``acc`` (ceil(W / h),) float32 scratch,
    so that the loads are contiguous."""
    na, w = out.shape
    h, nk = weights.shape
    for a in range(na):
        crow = c[i0 + a]
        orow = out[a]
        for p in range(h):
            nm = (w - p + h - 1) // h
            first = crow[j0:j0 + nm]
            w0 = weights[p, 0]
            for m in range(nm):
                acc[m] = w0 * first[m]
            for k in range(1, nk):
                ck = crow[j0 + k:j0 + k + nm]
                wk = weights[p, k]
                for m in range(nm):
                    acc[m] = _fma(wk, ck[m], acc[m])
            for m in range(nm):
                orow[h * m + p] = acc[m]


@numba.njit(**_JIT)
def upsample_rows(u, y0, node0, weights, out):  # pragma: no cover - compiled
    """``out[y - y0] = sum_k weights[y % h, k] u[y // h - node0 + k]`` for the rows
    ``y = y0 .. y0 + len(out) - 1``: the columns' results of :func:`upsample_columns`
    evaluated at every row, by FMA from ``k = 0``."""
    h, nk = weights.shape
    w = out.shape[1]
    for i in range(out.shape[0]):
        y = y0 + i
        p = y % h
        base = y // h - node0
        o = out[i]
        first = u[base]
        w0 = weights[p, 0]
        for j in range(w):
            o[j] = w0 * first[j]
        for k in range(1, nk):
            uk = u[base + k]
            wk = weights[p, k]
            for j in range(w):
                o[j] = _fma(wk, uk[j], o[j])
