"""Compiled per-pixel loops of the method (numba, ``cache=True``, ``nogil``, one thread).

What is here is the hand-written part of the detector: the bank's level weights and the
interpolation of the level responses in one pass, non-maximum suppression along the
gradient without remapped copies, hysteresis grown from the weak pixels, and exact order
statistics by a radix select. The filters stay OpenCV's.

Every loop reproduces, bit for bit, the float32 arithmetic of the numpy / OpenCV code it
replaced (same operations, same order, no contraction of a multiply and an add into an
FMA unless OpenCV itself uses one, as its bilinear interpolation does); the tests compare
them with plain numpy formulas and with ``cv2.remap``. The functions take checked,
C-contiguous arrays; validation happens at the public entry points.

Compiled code is cached in ``__pycache__`` (or ``NUMBA_CACHE_DIR``); a cold first call
compiles in a few seconds.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

_JIT = {"cache": True, "nogil": True}

_F0 = np.float32(0.0)
_F1 = np.float32(1.0)
_HALF = np.float32(0.5)
#: ``ScaleBank._log_index`` snaps to the integer within this (as float32, as numpy did).
_SNAP = np.float32(1e-5)


@intrinsic
def _fma(typingctx, a, b, c):
    """``a * b + c`` with one rounding (``llvm.fma.f32``: the FMA instruction where the
    CPU has one, the correctly rounded ``fmaf`` otherwise)."""
    if not (a == types.float32 and b == types.float32 and c == types.float32):
        return None
    sig = types.float32(types.float32, types.float32, types.float32)

    def codegen(context, builder, signature, args):
        f32 = ir.FloatType()
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(f32, [f32] * 3),
                                            "llvm.fma.f32")
        return builder.call(fn, args)

    return sig, codegen


@intrinsic
def _bits(typingctx, x):
    """The bits of a float32 as an int32 (a bit cast)."""
    if x != types.float32:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.IntType(32))

    return types.int32(types.float32), codegen


@intrinsic
def _from_bits(typingctx, i):
    """The float32 whose bits are the low 32 bits of the integer ``i`` (numba widens
    int32 arithmetic to int64)."""
    if not isinstance(i, types.Integer):
        return None

    def codegen(context, builder, signature, args):
        v = args[0]
        if i.bitwidth > 32:
            v = builder.trunc(v, ir.IntType(32))
        return builder.bitcast(v, ir.FloatType())

    return types.float32(i), codegen


#: Cephes' single-precision logarithm (S. L. Moshier): ``log(1 + f) ~ f - f**2/2 +
#: f**3 P(f)`` on ``sqrt(1/2) <= 1 + f < sqrt(2)``, ``P`` of degree 8, highest first; and
#: ``log 2`` split in two so that ``e log 2`` adds exactly.
_LOG_P = tuple(np.float32(c) for c in (
    7.0376836292e-2, -1.1514610310e-1, 1.1676998740e-1, -1.2420140846e-1, 1.4249322787e-1,
    -1.6668057665e-1, 2.0000714765e-1, -2.4999993993e-1, 3.3333331174e-1))
_LN2_HI = np.float32(0.693359375)
_LN2_LO = np.float32(-2.12194440e-4)
_SQRT2 = np.float32(1.41421356)


@numba.njit(inline="always")
def _logf(x):
    """Natural logarithm of a positive, normal float32, within about 1 ulp: the same bits
    on every CPU (numpy's ``log`` runs AVX2 or AVX-512 code by the machine, and the two
    can differ in the last bit). Exponent and mantissa by bit operations, the polynomial
    by explicit FMAs, so that it still vectorises."""
    i = _bits(x)
    # The exponent as a float without an integer conversion (AVX2 has none for the
    # int64 numba widens to, which kept the loop scalar): 2**23 + e' by its bits, exactly.
    e = _from_bits((i >> 23) | np.int32(0x4B000000)) - np.float32(8388735.0)
    m = _from_bits((i & np.int32(0x007FFFFF)) | np.int32(0x3F800000))  # in [1, 2)
    big = m > _SQRT2
    m = m * _HALF if big else m
    e = e + _F1 if big else e
    f = m - _F1
    z = f * f
    p = _LOG_P[0]
    p = _fma(p, f, _LOG_P[1])
    p = _fma(p, f, _LOG_P[2])
    p = _fma(p, f, _LOG_P[3])
    p = _fma(p, f, _LOG_P[4])
    p = _fma(p, f, _LOG_P[5])
    p = _fma(p, f, _LOG_P[6])
    p = _fma(p, f, _LOG_P[7])
    p = _fma(p, f, _LOG_P[8])
    y = p * f * z
    y = _fma(e, _LN2_LO, y)
    y = _fma(-_HALF, z, y)
    return _fma(e, _LN2_HI, f + y)


@numba.njit(**_JIT)
def log_ratio_of(sigma, sigma0, log_ratio, out):
    """``out = log(sigma / sigma0) / log_ratio`` (all float32, ``sigma`` (H, W) positive
    and normal) with :func:`_logf`."""
    h, w = sigma.shape
    for i in range(h):
        s = sigma[i]
        o = out[i]
        for j in range(w):
            o[j] = _logf(s[j] / sigma0) / log_ratio


@numba.njit(**_JIT)
def exp_scale(k, sigma0, log_ratio, out):
    """``out = sigma0 * exp(k * log_ratio)`` (``k`` float64, ``out`` float32, any one
    shape), with the C library's ``exp``: the same on every x86-64 CPU with FMA, where
    numpy's own varies with the CPU's vector extensions."""
    a = k.reshape(-1)
    o = out.reshape(-1)
    for p in range(a.size):
        o[p] = np.float32(sigma0 * math.exp(a[p] * log_ratio))


@numba.njit(error_model="numpy", **_JIT)
def lindeberg_select(stack, slot, coef, sigma0, log_ratio, lo, hi, out):
    """Lindeberg's scale per pixel from the bank's level responses, with the bits of the
    numpy formulas it replaced (:func:`rangescale.lindeberg_scale`).

    ``stack`` (2, S, H, W) float32 holds ``dx``, ``dy`` per level at ``slot[n]``;
    ``coef[n]`` (float32) scales level ``n``'s ``gx**2 + gy**2`` into its strength
    ``E[n]``. Per pixel: the first level of largest ``E`` (``np.argmax``), ``k`` that level
    kept one from the ends, ``c = (E[k-1] - 2 E[k]) + E[k+1]``, and where ``c < 0`` the
    vertex ``z = clip((E[k-1] - E[k+1]) / (2 c), -1, 1)`` (float32), else the best level's
    offset from ``k``; then ``out = clip(float32(sigma0 exp((k + z) log_ratio)), lo, hi)``
    with ``k + z`` in float64 and the C library's ``exp``.
    """
    levels = slot.size
    h, w = out.shape
    e = np.empty((levels, w), np.float32)
    best = np.empty(w, np.float32)  # level indices, exact in float32: selects stay wide
    top = np.empty(w, np.float32)
    x = np.empty(w, np.float64)
    two = np.float32(2.0)
    kmax = np.float32(levels - 2)
    for i in range(h):
        for n in range(levels):
            gx = stack[0, slot[n], i]
            gy = stack[1, slot[n], i]
            en = e[n]
            c = coef[n]
            for j in range(w):
                en[j] = c * (gx[j] * gx[j] + gy[j] * gy[j])
        e_first = e[0]
        for j in range(w):
            best[j] = _F0
            top[j] = e_first[j]
        for n in range(1, levels):
            en = e[n]
            fn = np.float32(n)
            for j in range(w):
                up = en[j] > top[j]
                best[j] = fn if up else best[j]
                top[j] = en[j] if up else top[j]
        for j in range(w):
            b = best[j]
            k = min(max(b, _F1), kmax)
            ik = np.int64(np.int32(k))
            em = e[ik - 1, j]
            e0 = e[ik, j]
            ep = e[ik + 1, j]
            curvature = (em - two * e0) + ep
            concave = curvature < _F0
            z = min(max((em - ep) / (two * curvature), -_F1), _F1)
            x[j] = np.float64(k) + np.float64(z if concave else b - k)
        o = out[i]
        for j in range(w):
            s = np.float32(sigma0 * math.exp(x[j] * log_ratio))
            o[j] = min(max(s, lo), hi)


# --- the scale bank ----------------------------------------------------------------------

@numba.njit(inline="always")
def _weight(z, offset):
    """Parabola weight of level ``k + offset`` at ``z = zf - k``, in float32 in the order
    ``ScaleBank`` documents: ``(z/2)(z-1)``, ``1 - z*z``, ``(z/2)(z+1)``."""
    if offset == 0:
        return _F1 - z * z
    h = _HALF * z
    if offset > 0:
        return h * (z + _F1)
    return h * (z - _F1)


@numba.njit(inline="always")
def _level_weight(z, k, n):
    """Weight of level ``n`` for a pixel with middle level ``k`` (float32) and
    ``z = zf - k``: zero unless ``n`` is ``k - 1``, ``k`` or ``k + 1``."""
    off = np.float32(n) - k
    w = _weight(z, 1) if off == _F1 else _weight(z, 0)
    w = _weight(z, -1) if off == -_F1 else w
    return w if np.abs(off) <= _F1 else _F0


@numba.njit(**_JIT)
def _snap3(zf, need):
    """:func:`snap_log_index` for three levels: the middle level is 1 everywhere, so the
    three weights are those of ``z = zf - 1`` and the rows' flags plain reductions."""
    h, w = zf.shape
    for i in range(h):
        row = zf[i]
        a0 = False
        a1 = False
        a2 = False
        for j in range(w):
            z = row[j]
            s = np.rint(z)
            z = s if np.abs(z - s) < _SNAP else z
            row[j] = z
            d = z - _F1
            a0 |= _weight(d, -1) != _F0
            a1 |= _weight(d, 0) != _F0
            a2 |= _weight(d, 1) != _F0
        need[0, i] = a0
        need[1, i] = a1
        need[2, i] = a2


@numba.njit(**_JIT)
def snap_log_index(zf, levels, need):
    """In place: ``zf`` snapped to the nearest integer within 1e-5.

    ``zf`` (H, W) float32 holds ``log_ratio(sigma / sigma0)`` on entry
    (:func:`log_ratio_of`). ``need`` (levels, H)
    bool is set where a row holds a pixel whose weight for that level is non-zero: those
    are the rows where the level's filter must be computed (a pixel at a bank scale
    weighs on that level alone).
    """
    h, w = zf.shape
    if levels == 3:
        _snap3(zf, need)
        return
    top = np.float32(levels - 2)
    for i in range(h):
        bits = np.int64(0)  # the levels weighing on some pixel of the row
        for j in range(w):
            z = zf[i, j]
            s = np.rint(z)
            z = s if np.abs(z - s) < _SNAP else z
            zf[i, j] = z
            k = min(max(s, _F1), top)
            d = z - k
            kk = np.int64(k)
            bits |= (np.int64(_weight(d, -1) != _F0) << (kk - 1)) | \
                (np.int64(_weight(d, 0) != _F0) << kk) | \
                (np.int64(_weight(d, 1) != _F0) << (kk + 1))
        for n in range(levels):
            need[n, i] = (bits >> n) & 1


@numba.njit(**_JIT)
def clamp_log_index(sigma, lo, hi, sigma0, log_ratio, levels, clamped, zf, need):
    """``np.clip``, :func:`log_ratio_of` and :func:`snap_log_index` in one pass, with the
    same bits: ``clamped = min(max(sigma, lo), hi)``, ``zf`` its snapped log index and
    ``need`` (levels, H) the rows where each level weighs on some pixel. ``sigma``
    (H, W) float32 must be finite."""
    h, w = sigma.shape
    top = np.float32(levels - 2)
    for i in range(h):
        s = sigma[i]
        c = clamped[i]
        zr = zf[i]
        for j in range(w):
            v = min(max(s[j], lo), hi)
            c[j] = v
            z = _logf(v / sigma0) / log_ratio
            r = np.rint(z)
            zr[j] = r if np.abs(z - r) < _SNAP else z
        bits = np.int64(0)  # the levels weighing on some pixel of the row
        for j in range(w):
            z = zr[j]
            k = min(max(np.rint(z), _F1), top)
            d = z - k
            # k through int32: AVX2 converts floats to int32 only, and a scalar
            # conversion to numba's int64 would keep the loop from vectorising.
            kk = np.int64(np.int32(k))
            bits |= (np.int64(_weight(d, -1) != _F0) << (kk - 1)) | \
                (np.int64(_weight(d, 0) != _F0) << kk) | \
                (np.int64(_weight(d, 1) != _F0) << (kk + 1))
        for n in range(levels):
            need[n, i] = (bits >> n) & 1


@numba.njit(**_JIT)
def level_weights(zf, levels, out):
    """``out[n]`` (levels, H, W) = level ``n``'s weight for the snapped index ``zf``."""
    h, w = zf.shape
    top = np.float32(levels - 2)
    for n in range(levels):
        for i in range(h):
            for j in range(w):
                z = zf[i, j]
                k = min(max(np.rint(z), _F1), top)
                out[n, i, j] = _level_weight(z - k, k, n)


@numba.njit(**_JIT)
def interpolate(zf, need, slot, stack, scales, out):
    """The interpolated responses ``out[c] = sum_n (w_n * scales[n]) * stack[c, slot[n]]``.

    Parameters
    ----------
    zf : (H, W) float32
        Snapped log index (:func:`snap_log_index`).
    need : (L, H) bool
        Rows where level ``n`` has a non-zero weight somewhere: only there does
        ``stack`` hold its responses. Elsewhere its weight is zero and it is skipped.
    slot : (L,) int64
        Index into ``stack``'s second axis of each level (-1 if never computed).
    stack : (C, S, H, W) float32
        Level responses of ``C`` kinds.
    scales : (L,) float32
        ``sigma_n`` (normalised responses) or ones.
    out : (C, H, W) float32

    Per pixel the terms are added in increasing level order, each product rounded as
    ``(w * scale) * F`` and the running sum as ``acc + term`` (from zero): numpy's
    order. Terms of levels with zero weight add a signed zero, which changes nothing
    but the sign of a zero sum.
    """
    levels = need.shape[0]
    n_kinds = stack.shape[0]
    h, w = zf.shape
    top = np.float32(levels - 2)
    for i in range(h):
        zr = zf[i]
        if levels == 3 and need[0, i] and need[1, i] and need[2, i]:
            # The default bank where all three levels weigh: one sweep, the weights
            # computed once per pixel, the same sums in the same order.
            s0, s1, s2 = slot[0], slot[1], slot[2]
            for c in range(n_kinds):
                f0 = stack[c, s0, i]
                f1 = stack[c, s1, i]
                f2 = stack[c, s2, i]
                o = out[c, i]
                for j in range(w):
                    d = zr[j] - _F1
                    acc = _F0 + f0[j] * (_weight(d, -1) * scales[0])
                    acc = acc + f1[j] * (_weight(d, 0) * scales[1])
                    o[j] = acc + f2[j] * (_weight(d, 1) * scales[2])
            continue
        for c in range(n_kinds):
            out[c, i, :] = _F0
        for n in range(levels):
            if not need[n, i]:
                continue
            sn = scales[n]
            if n_kinds == 2:  # the gradient: both kinds in one sweep over z
                f0 = stack[0, slot[n], i]
                f1 = stack[1, slot[n], i]
                o0 = out[0, i]
                o1 = out[1, i]
                for j in range(w):
                    z = zr[j]
                    k = min(max(np.rint(z), _F1), top)
                    wn = _level_weight(z - k, k, n) * sn
                    o0[j] = o0[j] + f0[j] * wn
                    o1[j] = o1[j] + f1[j] * wn
                continue
            for c in range(n_kinds):
                f = stack[c, slot[n], i]
                o = out[c, i]
                for j in range(w):
                    z = zr[j]
                    k = min(max(np.rint(z), _F1), top)
                    o[j] = o[j] + f[j] * (_level_weight(z - k, k, n) * sn)


# --- non-maximum suppression and hysteresis ----------------------------------------------

@numba.njit(inline="always")
def _lerp2(a, b, p00, p01, p10, p11):
    """OpenCV's bilinear step for float32 (4.11+): ``v0 = p00 + a (p01 - p00)``, ``v1``
    likewise, ``v0 + b (v1 - v0)``, each a single-rounding FMA."""
    v0 = _fma(a, p01 - p00, p00)
    v1 = _fma(a, p11 - p10, p10)
    return _fma(b, v1 - v0, v0)


@numba.njit(inline="always")
def _bilinear(m, x, y):
    """``cv2.remap(m, x, y, INTER_LINEAR, borderMode=BORDER_REPLICATE)`` at one point:
    exact fractional weights ``x - floor(x)``, neighbours clamped to the image."""
    h, w = m.shape
    fx = np.floor(x)
    fy = np.floor(y)
    ix = np.int64(fx)
    iy = np.int64(fy)
    x0 = min(max(ix, 0), w - 1)
    x1 = min(max(ix + 1, 0), w - 1)
    y0 = min(max(iy, 0), h - 1)
    y1 = min(max(iy + 1, 0), h - 1)
    return _lerp2(x - fx, y - fy, m[y0, x0], m[y0, x1], m[y1, x0], m[y1, x1])


@numba.njit(inline="always")
def _unit(gx, gy, norm, i, j):
    """The unit gradient ``(gx, gy) * (1 / norm)``, 0 where ``norm`` is 0."""
    nv = norm[i, j]
    inv = _F1 / nv  # inf where nv == 0, replaced by 0 (error_model="numpy")
    inv = inv if nv > _F0 else _F0
    return gx[i, j] * inv, gy[i, j] * inv


@numba.njit(inline="always")
def _ring_state(gx, gy, norm, mag, i, j, high):
    """0, 1 or 2 for a candidate next to the border (neighbours clamped)."""
    m = mag[i, j]
    ux, uy = _unit(gx, gy, norm, i, j)
    fi = np.float32(i)
    fj = np.float32(j)
    keep = (m >= _bilinear(mag, fj + ux, fi + uy)) & (m > _bilinear(mag, fj - ux, fi - uy))
    return np.uint8(keep) + np.uint8(keep & (m > high))


_M1 = np.float32(-1.0)


@numba.njit(inline="always")
def _taps(lx, ly, a00, a01, a02, a10, a11, a12, a20, a21, a22):
    """The four bilinear neighbours of a point in the 3x3 block ``a`` around a pixel:
    its cell starts one column left when ``lx``, one row up when ``ly``."""
    l0 = a00 if lx else a01
    r0 = a01 if lx else a02
    l1 = a10 if lx else a11
    r1 = a11 if lx else a12
    l2 = a20 if lx else a21
    r2 = a21 if lx else a22
    return (l0 if ly else l1), (r0 if ly else r1), (l1 if ly else l2), (r1 if ly else r2)


@numba.njit(error_model="numpy", **_JIT)
def _suppress_row(gx, gy, norm, mag, i, low, high, st):
    """:func:`suppress` on columns ``2 .. W-3`` of an inner row ``i``, without gathers.

    Both points lie in the 3x3 block around the pixel unless the unit step reaches a
    full pixel (``|u| = 1`` up to rounding): the cells are picked from the block by
    selects, so the loop reads only contiguous rows and vectorises. Pixels whose cell
    falls outside the block get 255, for :func:`_ring_state` to redo. Indices are
    unsigned, so that numba emits no negative-index test (which would turn the loads
    into gathers).
    """
    w = mag.shape[1]
    one = np.uint64(1)
    up = mag[i - 1]
    mid = mag[i]
    dn = mag[i + 1]
    g_x = gx[i]
    g_y = gy[i]
    nr = norm[i]
    fi = np.float32(i)
    for j in range(2, w - 2):
        ju = np.uint64(j)
        m = mid[ju]
        nv = nr[ju]
        inv = _F1 / nv  # inf where nv == 0, replaced by 0
        inv = inv if nv > _F0 else _F0
        ux = g_x[ju] * inv
        uy = g_y[ju] * inv
        fj = np.float32(j)
        xf = fj + ux
        yf = fi + uy
        xb = fj - ux
        yb = fi - uy
        fxf = np.floor(xf)
        fyf = np.floor(yf)
        fxb = np.floor(xb)
        fyb = np.floor(yb)
        oxf = fxf - fj
        oyf = fyf - fi
        oxb = fxb - fj
        oyb = fyb - fi
        ok = ((oxf == _M1) | (oxf == _F0)) & ((oyf == _M1) | (oyf == _F0)) & \
            ((oxb == _M1) | (oxb == _F0)) & ((oyb == _M1) | (oyb == _F0))
        a00 = up[ju - one]
        a01 = up[ju]
        a02 = up[ju + one]
        a10 = mid[ju - one]
        a12 = mid[ju + one]
        a20 = dn[ju - one]
        a21 = dn[ju]
        a22 = dn[ju + one]
        p00, p01, p10, p11 = _taps(oxf == _M1, oyf == _M1, a00, a01, a02, a10, m, a12,
                                   a20, a21, a22)
        fwd = _lerp2(xf - fxf, yf - fyf, p00, p01, p10, p11)
        p00, p01, p10, p11 = _taps(oxb == _M1, oyb == _M1, a00, a01, a02, a10, m, a12,
                                   a20, a21, a22)
        bwd = _lerp2(xb - fxb, yb - fyb, p00, p01, p10, p11)
        keep = (m >= fwd) & (m > bwd) & (m > low)
        s = np.uint8(keep) + np.uint8(keep & (m > high))
        st[ju] = s if ok else np.uint8(255)


@numba.njit(error_model="numpy", **_JIT)
def suppress(gx, gy, norm, mag, mask, use_mask, low, high, state, weak):
    """Non-maximum suppression along the gradient, with the thresholds in the same pass.

    ``state`` (H, W) uint8 gets 0 (suppressed, at or below ``low``, outside ``mask``, or
    on the one-pixel border), 1 (kept, above ``low``) or 2 (kept, above ``high`` too).
    The unit gradient is ``(gx, gy) * (1 / norm)`` (0 where ``norm`` is 0); ``mag`` one
    step forwards and backwards along it is interpolated bilinearly
    (:func:`_bilinear`), and a pixel is kept when its ``mag`` is ``>=`` the forward and
    ``>`` the backward value. All float32. The flat indices of the pixels with state 1
    go to ``weak`` (int64, at least H * W); returns their number.

    Inner pixels go through the vectorised :func:`_suppress_row`; the ring next to the
    border, and the rare pixel whose step reaches a full pixel, through the clamped
    :func:`_ring_state`.
    """
    h, w = mag.shape
    state[0, :] = 0
    state[h - 1, :] = 0
    n_weak = 0
    for i in range(1, h - 1):
        st = state[i]
        mr = mag[i]
        st[0] = 0
        st[w - 1] = 0
        if i == 1 or i == h - 2 or w < 5:
            for j in range(1, w - 1):
                st[j] = _ring_state(gx, gy, norm, mag, i, j, high) if mr[j] > low else 0
        else:
            _suppress_row(gx, gy, norm, mag, i, low, high, st)
            for j in (1, w - 2):
                st[j] = _ring_state(gx, gy, norm, mag, i, j, high) if mr[j] > low else 0
            for j in range(2, w - 2):
                if st[j] == 255:
                    st[j] = _ring_state(gx, gy, norm, mag, i, j, high) if mr[j] > low \
                        else 0
        if use_mask:
            mk = mask[i]
            for j in range(w):
                st[j] = st[j] if mk[j] else 0
        base = i * w
        for j in range(w):
            weak[n_weak] = base + j
            n_weak += st[j] == 1
    return n_weak


@numba.njit(**_JIT)
def link(state, weak, n_weak, stack):
    """Hysteresis in place, from the weak side: every pixel of ``state == 2`` is an edge,
    and a pixel of ``state == 1`` is one when its 8-connected component of 1s touches a
    2. Those components are grown from ``weak[:n_weak]`` (flat indices of the 1s); their
    pixels end as 3 (edge) or 4 (not). Returns nothing; edges are ``state`` 2 and 3.

    Weak pixels are a minority of the kept ones, so this visits far fewer pixels than a
    flood from the strong side. The one-pixel border of ``state`` must be 0 (as
    :func:`suppress` leaves it), so that the eight neighbours of a pixel are flat offsets
    with no bounds to test. ``stack`` is int64 scratch of at least ``n_weak`` entries.
    """
    w = state.shape[1]
    flat = state.reshape(-1)
    offsets = np.array([-w - 1, -w, -w + 1, -1, 1, w - 1, w, w + 1], np.int64)
    for t in range(n_weak):
        p0 = weak[t]
        if flat[p0] != 1:
            continue
        flat[p0] = 4
        stack[0] = p0
        top = 1
        size = 0  # the component is stack[:size] once grown
        touches = False
        while size < top:
            p = stack[size]
            size += 1
            for k in range(8):
                q = p + offsets[k]
                v = flat[q]
                touches |= v == 2
                if v == 1:
                    flat[q] = 4
                    stack[top] = q
                    top += 1
        if touches:
            for c in range(size):
                flat[stack[c]] = 3


# --- order statistics --------------------------------------------------------------------

@numba.njit(inline="always")
def _key(bits):
    """float32 bits (uint32) -> key in ``[0, 2**32)`` (int64) in the floats' order (NaN
    excepted): the sign bit set for non-negative values, all 32 bits flipped for negative
    ones. No branch; int64 because numba widens uint32 arithmetic to it."""
    b = np.int64(bits)
    return b ^ (((b >> 31) * np.int64(0x7FFFFFFF)) | np.int64(0x80000000))


@numba.njit(inline="always")
def _rank_bin(hist, rank):
    """``(b, before)``: the bin holding 0-based ``rank`` and the count below it."""
    before = 0
    for b in range(hist.size):
        if before + hist[b] > rank:
            return b, before
        before += hist[b]
    return hist.size - 1, before - hist[hist.size - 1]


@numba.njit(inline="always")
def _next_key(bits, mask, use_mask, utop):
    """Smallest key whose top 16 bits exceed ``utop`` (0xFFFFFFFF if none)."""
    above = np.int64(0xFFFFFFFF)
    for p in range(bits.size):
        if use_mask and not mask[p]:
            continue
        k = _key(bits[p])
        if (k >> 16) > utop and k < above:
            above = k
    return above


@numba.njit(**_JIT)
def order_stats(bits, mask, use_mask, rank, hist):
    """Keys of the ``rank``-th and ``rank + 1``-th smallest (0-based) of the float32
    values whose bits are ``bits`` (flat uint32), over ``mask`` when ``use_mask``.

    A radix select on the keys (:func:`_key`): a 65536-bin histogram (``hist``, int32
    scratch of that size: fewer than 2**31 values) of their top 16 bits finds the bin
    holding the rank, a second pass histograms the low 16 bits of that bin's values.
    Exact, O(n), no copy and no sort. When the next value lies in a later bin, a third
    pass finds that bin's smallest key (rare). The second key equals the first when the
    rank is the last; convert keys back with :func:`key_to_float`.
    """
    n = bits.size
    sixteen = 16
    hist[:] = 0
    for p in range(n):
        if use_mask and not mask[p]:
            continue
        hist[_key(bits[p]) >> sixteen] += 1
    top, before = _rank_bin(hist, rank)
    in_bin = hist[top]
    has_next = False
    for b in range(top + 1, hist.size):
        if hist[b] > 0:
            has_next = True
            break
    r = rank - before
    hist[:] = 0
    utop = np.int64(top)
    for p in range(n):
        if use_mask and not mask[p]:
            continue
        k = _key(bits[p])
        if (k >> sixteen) == utop:
            hist[k & 0xFFFF] += 1
    low, seen = _rank_bin(hist, r)
    key_lo = (utop << sixteen) | np.int64(low)
    if r + 1 < seen + hist[low]:
        return key_lo, key_lo
    if r + 1 < in_bin:
        for b in range(low + 1, hist.size):
            if hist[b] > 0:
                return key_lo, (utop << sixteen) | np.int64(b)
    if not has_next:
        return key_lo, key_lo
    return key_lo, _next_key(bits, mask, use_mask, utop)


#: :func:`order_stats_bracket` samples every this many values ...
_SAMPLE_STRIDE = 16
#: ... and brackets the rank by this many binomial standard deviations of the sample.
_SAMPLE_SDS = 4.0


@numba.njit(**_JIT)
def order_stats_bracket(bits, rank, hist, buf):
    """:func:`order_stats` (no mask) in one pass over the values after a look at a
    sample; ``(True, key_lo, key_hi)``, or ``(False, 0, 0)`` when the bracket missed
    (the caller then runs :func:`order_stats`, which is always exact).

    Every ``_SAMPLE_STRIDE``-th value's top 16 key bits are histogrammed (``hist``,
    65536 int32 scratch); the bins holding the sample's ranks ``rank m / n`` plus and
    minus ``_SAMPLE_SDS`` binomial standard deviations give a bracket of keys (open at
    the sample's ends). One pass
    over all values then counts those below it and gathers the keys inside it into
    ``buf`` (int64 scratch; more than it holds is a miss), and the two order statistics
    are taken from the sorted gathered keys when both lie inside. Exact whenever it
    answers: the keys order the floats exactly.
    """
    n = bits.size
    m = (n + _SAMPLE_STRIDE - 1) // _SAMPLE_STRIDE
    hist[:] = 0
    for i in range(m):
        hist[_key(bits[i * _SAMPLE_STRIDE]) >> 16] += 1
    p = (rank + 0.5) / n
    spread = _SAMPLE_SDS * math.sqrt(m * p * (1.0 - p)) + 8.0
    r_lo = max(int(rank * m / n - spread), 0)
    r_hi = min(int(rank * m / n + spread), m - 1)
    b_lo, _ = _rank_bin(hist, r_lo)
    b_hi, _ = _rank_bin(hist, r_hi)
    # At the sample's ends the bracket is open: the values' own extremes may lie past
    # the sample's.
    k_lo = np.int64(b_lo) << 16 if r_lo > 0 else np.int64(0)
    k_hi = ((np.int64(b_hi) + 1) << 16) - 1 if r_hi < m - 1 else np.int64(0xFFFFFFFF)
    cap = buf.size - 1
    below = 0
    inside = 0
    for i in range(n):
        k = _key(bits[i])
        below += k < k_lo
        buf[min(inside, cap)] = k
        inside += (k >= k_lo) & (k <= k_hi)
    if inside > cap or below > rank or rank + 1 >= below + inside:
        return False, np.int64(0), np.int64(0)
    got = np.sort(buf[:inside])
    return True, got[rank - below], got[rank - below + 1]


def key_to_float(key: int) -> np.float32:
    """The float32 value of an :func:`order_stats` key."""
    k = int(key)
    bits = k ^ 0x80000000 if k & 0x80000000 else ~k & 0xFFFFFFFF
    return np.array([bits], np.uint32).view(np.float32)[0]
