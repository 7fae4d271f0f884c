"""Compiled inner loop of :func:`rangescale.stereo.stereo_match`: the SSD cost scan and
winner-take-all for both images, one image row at a time.

The cost block of a row is laid out ``(W, D)`` with the disparity innermost and falling,
slot ``k`` holding ``d = d_hi - k``, so that every step is a contiguous loop that the
compiler vectorises: the right image's samples ``R(u - d)`` and the right pixels
``u - d`` that a left pixel's costs belong to both rise with ``k``. The vertical window
sums are float32, recomputed from scratch every 32 rows, and the running sum along the
row float64 (no drift); costs are compared as float32 with the
index ``d - d_lo`` packed into the low mantissa bits, so that one unsigned minimum gives
value and index.
"""

from __future__ import annotations

import numba
import numpy as np

from rangescale._kernels import _fma

#: Bit pattern of float32 +inf; every finite non-negative float32 is below it as uint32.
INF_BITS = np.uint32(0x7F800000)


#: Rows between two recomputations of the float32 vertical sums from scratch: the
#: running sums then carry the rounding of at most this many updates.
_REFRESH = 32


@numba.njit(cache=True, nogil=True)
def _column(L, Rp, c, rows, signs, n_d, vc):  # pragma: no cover - compiled
    """``vc[k] += sum_j signs[j] * (L[rows[j], c] - Rp[rows[j], c + k])**2`` (with
    ``Rp`` the right image padded on the left by ``d_hi`` columns, ``Rp[j, c + k]`` is
    ``R(j, c - d)`` for ``d = d_hi - k``), the rows in order, each term one explicit FMA:
    no ``fastmath``, so that no CPU's vector width reorders the sums."""
    for j in range(rows.shape[0]):
        lv = L[rows[j], c]
        rrow = Rp[rows[j], c:c + n_d]
        sg = signs[j]
        for k in range(n_d):
            diff = lv - rrow[k]
            vc[k] = _fma(sg, diff * diff, vc[k])


@numba.njit(inline="always")
def _step(L, Rp, c, row_in, row_out, n_d, vc):  # pragma: no cover - compiled
    """:func:`_column` for one row in (sign +1) and one out (sign -1), in one sweep of
    ``vc`` with the same two FMAs per slot in the same order."""
    li = L[row_in, c]
    lo = L[row_out, c]
    ri = Rp[row_in, c:c + n_d]
    ro = Rp[row_out, c:c + n_d]
    one = np.float32(1.0)
    for k in range(n_d):
        a = li - ri[k]
        b = lo - ro[k]
        vc[k] = _fma(-one, b * b, _fma(one, a * a, vc[k]))


@numba.njit(cache=True, nogil=True)
def wta_rows(L, Rp, d_lo, d_hi, win, bits, i0, i1, best_l, best_r, s_minus,
             s_plus):  # pragma: no cover - compiled
    """Winner-take-all of both images for output rows ``i0:i1``.

    Parameters
    ----------
    L : (H, W) float32
        Left LoG image.
    Rp : (H, W + d_hi) float32
        Right LoG image padded on the left by ``d_hi`` columns (edge values).
    d_lo, d_hi, win, bits : int
        Disparity range, odd window side, low mantissa bits that carry the index.
    best_l, best_r : (i1 - i0, W) uint32, written
        Packed winning window SSD (float32 bits with ``d - d_lo`` in the low ``bits``)
        of the left and the right image; ``>= INF_BITS`` where no disparity was tried.
    s_minus, s_plus : (i1 - i0, W) uint32, written
        Float32 bits of the left winner's window SSD at ``d - 1`` and ``d + 1`` (low
        ``bits`` cleared); ``>= INF_BITS`` where undefined.

    Notes
    -----
    Per row, column ``c`` of the vertical sums is brought up to date (one row in, one
    out; from scratch every ``_REFRESH`` rows) just before the horizontal running sum
    takes it in, so that the (W, D) block is read and written once per row.
    """
    h, w = L.shape
    n_d = d_hi - d_lo + 1
    half = win // 2
    low = np.uint32((1 << bits) - 1)
    mask = ~low
    V = np.zeros((w, n_d), np.float32)  # vertical window sums
    H = np.zeros(n_d)  # horizontal running sum of V, float64
    crow = np.empty(n_d, np.float32)
    cbits = crow.view(np.uint32)
    # The index d - d_lo of slot k, and +inf's bits with it for "no match".
    kidx = (d_hi - d_lo - np.arange(n_d)).astype(np.uint32)
    kinf = kidx | INF_BITS
    all_rows = np.empty(win, np.int64)
    plus = np.ones(win, np.float32)
    step_rows = np.empty(2, np.int64)
    for i in range(i0, i1):
        fresh = (i - i0) % _REFRESH == 0
        if fresh:
            for j in range(win):
                all_rows[j] = min(max(i - half + j, 0), h - 1)
        else:  # row i + half comes in, row i - half - 1 goes out (borders repeated)
            step_rows[0] = min(max(i + half, 0), h - 1)
            step_rows[1] = min(max(i - half - 1, 0), h - 1)
        r = i - i0
        br = best_r[r]
        br[:] = INF_BITS
        done = -1  # columns of V up to date for row i
        for x in range(w):
            while done < min(x + half, w - 1):
                done += 1
                vc = V[done]
                if fresh:
                    vc[:] = 0.0
                    _column(L, Rp, done, all_rows, plus, n_d, vc)
                else:
                    _step(L, Rp, done, step_rows[0], step_rows[1], n_d, vc)
            if x == 0:  # the window at x = 0, border replicated
                H[:] = 0.0
                for xx in range(-half, half + 1):
                    src = V[min(max(xx, 0), w - 1)]
                    for k in range(n_d):
                        H[k] += src[k]
                for k in range(n_d):
                    crow[k] = np.float32(max(H[k], 0.0))
            else:
                add = V[min(x + half, w - 1)]
                sub = V[max(x - half - 1, 0)]
                for k in range(n_d):  # the running sum and its float32 cost in one sweep
                    hk = H[k] + (np.float64(add[k]) - np.float64(sub[k]))
                    H[k] = hk
                    crow[k] = np.float32(max(hk, 0.0))
            # Slots k < d_hi - x have d > x: no right pixel, no match.
            k0 = min(max(d_hi - x, 0), n_d)
            bl = INF_BITS | low
            cbits[:k0] = kinf[:k0]
            # Slices from k0, so that the loops index from 0 (no negative-index checks,
            # which would keep the compiler from vectorising).
            cs, ks = cbits[k0:], kidx[k0:]
            # Slot k belongs to the right pixel x - d = x - d_hi + k.
            rs = br[x - d_hi + k0:x - d_hi + n_d]
            for k in range(n_d - k0):
                p = (cs[k] & mask) | ks[k]
                cs[k] = p
                bl = min(bl, p)
                rs[k] = min(rs[k], p)
            best_l[r, x] = bl
            # The costs at d -/+ 1 (slots k +/- 1) with the index bits cleared.
            if bl < INF_BITS:
                kb = d_hi - d_lo - np.int64(bl & low)
                s_minus[r, x] = cbits[kb + 1] & mask if kb + 1 < n_d else INF_BITS
                s_plus[r, x] = cbits[kb - 1] & mask if kb > 0 else INF_BITS
            else:
                s_minus[r, x] = INF_BITS
                s_plus[r, x] = INF_BITS


@numba.njit(cache=True, nogil=True)
def far_counts(winners, win, step, stride, where):  # pragma: no cover - compiled
    """Per pixel where ``where`` holds, over its ``win x win`` window (cut at the image
    border; every ``stride``-th row and column of it, centred): how many winners there
    are (``winners >= 0``) and how many of them differ from the centre's by more than
    ``step``.

    Parameters
    ----------
    winners : (H, W) int32
        Integer disparity per pixel, ``-1`` where it does not count.
    win : int
        Odd window side.
    step : float
        Largest difference that is not a depth step.
    stride : int
        Sampling step inside the window (1: every pixel).
    where : (H, W) bool
        The pixels to count at; elsewhere both counts are 0.

    Returns
    -------
    n, far : (H, W) int32
    """
    h, w = winners.shape
    reach = (win // 2 // stride) * stride
    n = np.zeros((h, w), np.int32)
    far = np.zeros((h, w), np.int32)
    for y in range(h):
        for x in range(w):
            if not where[y, x]:
                continue
            c = winners[y, x]
            nn = ff = 0
            for yy in range(y - reach, y + reach + 1, stride):
                if yy < 0 or yy >= h:
                    continue
                row = winners[yy]
                for xx in range(x - reach, x + reach + 1, stride):
                    if 0 <= xx < w and row[xx] >= 0:
                        nn += 1
                        ff += abs(row[xx] - c) > step
            n[y, x] = nn
            far[y, x] = ff
    return n, far


@numba.njit(cache=True, nogil=True)
def decode(packed_l, packed_r, s_minus, s_plus, d_lo, d_hi, bits, win,
           lr_tolerance):  # pragma: no cover - compiled
    """Winners, parabola and left-right check from :func:`wta_rows`' output.

    Returns
    -------
    disp : (H, W) float32
        ``d + clip((S- - S+) / (2 (S- - 2 S0 + S+)), -0.5, 0.5)`` where the parabola is
        defined (``ok``), else the integer winner ``d``.
    best_d : (H, W) int32
        Integer winner, -1 where nothing was tried.
    best : (H, W) float32
        Winning window SSD (sum; index bits cleared), NaN where nothing was tried.
    found, ok, lr_ok, margin : (H, W) bool
        A disparity was tried; the winner is interior with positive curvature; the right
        image's winner at ``u - rint(disp)`` is within ``lr_tolerance + 0.5`` px; the
        window around the match leaves the right image (or nothing was tried).
    """
    h, w = packed_l.shape
    low = np.uint32((1 << bits) - 1)
    mask = ~low
    disp = np.empty((h, w), np.float32)
    best_d = np.empty((h, w), np.int32)
    best = np.empty((h, w), np.float32)
    found = np.zeros((h, w), np.bool_)
    ok = np.zeros((h, w), np.bool_)
    lr_ok = np.zeros((h, w), np.bool_)
    margin = np.ones((h, w), np.bool_)
    bits_row = np.empty(1, np.uint32)
    as_float = bits_row.view(np.float32)
    half = win // 2
    for i in range(h):
        for x in range(w):
            p = packed_l[i, x]
            if p >= INF_BITS:
                best_d[i, x] = -1
                best[i, x] = np.nan
                disp[i, x] = -1.0
                continue
            d = d_lo + np.int64(p & low)
            bits_row[0] = p & mask
            s0 = as_float[0]
            found[i, x] = True
            best_d[i, x] = d
            best[i, x] = s0
            margin[i, x] = x - d < half
            dd = np.float32(d)
            sm, sp = s_minus[i, x], s_plus[i, x]
            if d > d_lo and d < d_hi and sm < INF_BITS and sp < INF_BITS:
                bits_row[0] = sm
                fm = as_float[0]
                bits_row[0] = sp
                fp = as_float[0]
                curv = fm - 2 * s0 + fp
                if curv > 0:
                    ok[i, x] = True
                    off = (fm - fp) / (2 * curv)
                    dd += min(max(off, np.float32(-0.5)), np.float32(0.5))
            disp[i, x] = dd
            xr = min(max(x - np.int64(np.rint(dd)), 0), w - 1)
            q = packed_r[i, xr]
            if q < INF_BITS:
                back = d_lo + np.int64(q & low)
                lr_ok[i, x] = abs(dd - back) <= lr_tolerance + 0.5
    return disp, best_d, best, found, ok, lr_ok, margin


@numba.njit(cache=True, nogil=True)
def valid_mean3(values, valid, tolerance):  # pragma: no cover - compiled
    """3x3 mean over the valid neighbours within ``tolerance`` of the centre's value
    (the centre included); invalid pixels keep their value."""
    h, w = values.shape
    out = values.copy()
    tol = np.float32(tolerance)
    s = np.zeros(w, np.float32)
    n = np.zeros(w, np.float32)
    for i in range(h):
        s[:] = 0.0
        n[:] = 0.0
        c = values[i]
        for yy in range(max(i - 1, 0), min(i + 2, h)):
            row, ok = values[yy], valid[yy]
            for dx in range(-1, 2):
                # Columns x with x + dx inside the row, as slices that start at 0.
                x0, x1 = max(0, -dx), min(w, w - dx)
                cc, nb, nv = c[x0:x1], row[x0 + dx:x1 + dx], ok[x0 + dx:x1 + dx]
                ss, nn = s[x0:x1], n[x0:x1]
                for x in range(x1 - x0):
                    take = nv[x] and abs(nb[x] - cc[x]) <= tol
                    ss[x] += nb[x] if take else np.float32(0.0)
                    nn[x] += np.float32(1.0) if take else np.float32(0.0)
        vi, oi = valid[i], out[i]
        for x in range(w):
            if vi[x]:
                oi[x] = s[x] / n[x]
    return out


@numba.njit(cache=True, nogil=True)
def shifted_ssd(L, R, disp, where, win):  # pragma: no cover - compiled
    """Window mean of ``(L(u) - R(u - disp(u)))**2`` with one disparity for the whole
    window, the right image interpolated linearly (and its border repeated); +inf
    where ``where`` is False.

    Parameters
    ----------
    L, R : (H, W) float32
    disp : (H, W) float32
    where : (H, W) bool
    win : int
        Odd window side; the window is cut at the image border.
    """
    h, w = L.shape
    half = win // 2
    out = np.full((h, w), np.inf, np.float32)
    for i in range(h):
        for x in range(w):
            if not where[i, x]:
                continue
            # One disparity for the window: the same interpolation weight t and integer
            # offset fl (u = xx - d = xx + fl + t) for every sample.
            fl = np.int64(np.floor(-disp[i, x]))
            t = np.float32(-disp[i, x] - fl)
            s = np.float32(0.0)
            n = 0
            xa, xb = max(x - half, 0), min(x + half + 1, w)
            for yy in range(max(i - half, 0), min(i + half + 1, h)):
                lrow, rrow = L[yy], R[yy]
                for xx in range(xa, xb):
                    a = rrow[min(max(xx + fl, 0), w - 1)]
                    b = rrow[min(max(xx + fl + 1, 0), w - 1)]
                    diff = lrow[xx] - (a + t * (b - a))
                    s += diff * diff
                n += xb - xa
            out[i, x] = s / n
    return out


@numba.njit(cache=True, nogil=True)
def slope_blocks(values, valid, block):  # pragma: no cover - compiled
    """Per ``block x block`` tile, the count and the sum of the same-surface central
    differences ``(d(x + 1) - d(x - 1)) / 2`` along rows and down columns: a difference
    counts where the three pixels are valid and each step is below 1 px.

    Returns
    -------
    n_u, s_u, n_v, s_v : (ceil(H / block), ceil(W / block)) ndarray of float64
    """
    h, w = values.shape
    bh, bw = (h + block - 1) // block, (w + block - 1) // block
    n_u = np.zeros((bh, bw))
    s_u = np.zeros((bh, bw))
    n_v = np.zeros((bh, bw))
    s_v = np.zeros((bh, bw))
    for i in range(h):
        bi = i // block
        for x in range(w):
            if not valid[i, x]:
                continue
            d = values[i, x]
            bx = x // block
            if 0 < x < w - 1 and valid[i, x - 1] and valid[i, x + 1]:
                a, b = values[i, x - 1], values[i, x + 1]
                if abs(b - d) < 1 and abs(d - a) < 1:
                    n_u[bi, bx] += 1.0
                    s_u[bi, bx] += (b - a) / 2
            if 0 < i < h - 1 and valid[i - 1, x] and valid[i + 1, x]:
                a, b = values[i - 1, x], values[i + 1, x]
                if abs(b - d) < 1 and abs(d - a) < 1:
                    n_v[bi, bx] += 1.0
                    s_v[bi, bx] += (b - a) / 2
    return n_u, s_u, n_v, s_v
