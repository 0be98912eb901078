"""Elementary functions written so that LLVM vectorises the loops that call them (layer L0).

numba calls libm for ``np.tanh``, ``np.sin`` and ``np.cos``, one value at a time. The functions
here are branch-free (both sides of a range test computed, one selected), so that a loop of
them over an array computes four values per instruction with AVX2: :func:`tanh_inplace` for
NDO-SMC's twelve observer tanh, :func:`sincos` for the angles of the plant's block
(:mod:`ftcanalysis.model.block`). Both are within one ulp of the correctly rounded result
(``tests/test_fastmath.py``: mpmath at 40 digits; libm's are within one ulp too, so the two
differ in some last bits). Called one value at a time they are slower than libm's.
:func:`tanh_inplace` skips the ``exp`` side of its values when none needs it, and the block
takes :func:`sincos_unreduced` of angles below pi/4 (:func:`unreduced`), which skips the
reduction by pi/2 and the quadrant's selection: the same bits either way.

With the environment variable ``FTC_STRICT_MATH=1`` (read when the package is imported) every
function here calls libm instead: the kernels then give the bits of libm's functions, and the
cache folders are other ones (:func:`ftcanalysis._cache.source_hash` includes the setting).
``tests/test_fastmath.py`` compares the two on every built-in scenario and controller.
"""

import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from ._cache import STRICT_MATH
from ._jit import njit

__all__ = ["STRICT", "tanh_inplace", "sincos", "unreduced", "sincos_unreduced"]

#: Whether libm's functions are used (``FTC_STRICT_MATH`` set to anything but ``""`` or ``"0"``).
STRICT = STRICT_MATH


@intrinsic
def _double_from_bits(typingctx, bits):
    """The float64 whose IEEE 754 bits are the int64 ``bits``."""
    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], context.get_value_type(types.float64))

    return types.float64(types.int64), codegen


@intrinsic
def _opaque(typingctx, n):
    """``n`` (an int64), hidden from LLVM's optimiser (an empty inline assembly statement that
    returns its operand), so that a loop of a constant count that LLVM would unroll fully into
    scalar code before its loop vectoriser runs stays a loop, which it vectorises."""
    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.IntType(64), [ir.IntType(64)])
        return builder.asm(fnty, "", "=r,0", [args[0]], side_effect=False)

    return types.int64(types.int64), codegen


# exp(y) for 0 <= y <= 40 as fdlibm's __ieee754_exp computes it without its branches:
# y = k ln2 + hi - lo (two-part ln2), exp(r) = 1 - ((lo - r c / (2 - c)) - hi) with
# c = r - t R(t), t = r^2 (fdlibm's degree-5 Remez polynomial), 2^k from its exponent bits.
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e+00
_ROUND = 6755399441055744.0          # 1.5 * 2^52: adding and subtracting it rounds to an integer
_EXP_R = (1.66666666666666019037e-01, -2.77777777770155933842e-03, 6.61375632143793436117e-05,
          -1.65339022054652515390e-06, 4.13813679705723846039e-08)

# tanh(x) = x + x^3 P(x^2) / Q(x^2) on |x| < 0.625 (Cephes' tanh.c); above,
# 1 - 2 / (exp(2|x|) + 1); tanh rounds to 1 above 19.06.
_TANH_P = (-9.64399179425052238628e-1, -9.92877231001918586564e1, -1.61468768441708447952e3)
_TANH_Q = (1.12811678491632931402e2, 2.23548839060100448583e3, 4.84406305325125486048e3)
_T_SMALL = 0.625
_T_ONE = 19.1


@njit(inline="always")
def _exp_0_40(y):
    """``exp(y)`` for ``0 <= y <= 40``, branch-free."""
    kf = (y * _INV_LN2 + _ROUND) - _ROUND
    hi = y - kf * _LN2_HI
    lo = kf * _LN2_LO
    r = hi - lo
    t = r * r
    c = r - t * (_EXP_R[0] + t * (_EXP_R[1] + t * (_EXP_R[2] + t * (_EXP_R[3] + t * _EXP_R[4]))))
    return ((1.0 - ((lo - (r * c) / (2.0 - c)) - hi))
            * _double_from_bits((np.int64(kf) + 1023) << 52))


@njit(inline="always")
def _tanh_rational(a, z):
    """Cephes' ``tanh(a)`` for ``0 <= a < 0.625``, ``z = a^2``."""
    return a + a * z * (((_TANH_P[0] * z + _TANH_P[1]) * z + _TANH_P[2])
                        / (((z + _TANH_Q[0]) * z + _TANH_Q[1]) * z + _TANH_Q[2]))


@njit(inline="always")
def _tanh(x):
    """``tanh(x)``, branch-free (both branches computed, one selected); NaN stays NaN."""
    a = min(abs(x), _T_ONE)
    a = a if a == a else x
    small = _tanh_rational(a, a * a)
    large = 1.0 - 2.0 / (_exp_0_40(2.0 * a) + 1.0)
    return np.copysign(small if a < _T_SMALL else large, x)


@njit(inline="always")
def tanh_inplace(a, start, n):
    """``a[start:start + n] = tanh(a[start:start + n])`` (libm's under ``FTC_STRICT_MATH``).

    When every value is below 0.625 in magnitude (NDO-SMC's observers at every step of the
    built-in scenarios' flights that stay up) only the rational side is computed, one vectorised
    loop; else both sides of every value, another one. The same bits either way. The two
    loops' trip counts select which runs (a loop inside a branch would count references to
    ``a`` in a kernel's time loop), hidden from LLVM: with NDO-SMC's constant ``n`` of 12 it
    unrolled the rational loop into twelve scalar copies before it could vectorise it.
    """
    if STRICT:
        for i in range(n):
            a[start + i] = np.tanh(a[start + i])
    else:
        small = True
        for i in range(n):
            small &= abs(a[start + i]) < _T_SMALL
        n_small = _opaque(n if small else 0)    # else the loop of 12 was 12 scalar copies
        for i in range(n_small):
            v = a[start + i]
            m = abs(v)
            a[start + i] = np.copysign(_tanh_rational(m, m * m), v)
        for i in range(n - n_small):
            a[start + i] = _tanh(a[start + i])


# sin and cos: x = n pi/2 + y + yy by Cody-Waite reduction in three parts (fdlibm's pio2_1,
# pio2_2, pio2_2t: exact products for |n| < 2^20), then fdlibm's kernels __kernel_sin and
# __kernel_cos on |y| <= pi/4 with the tail yy, and the quadrant n mod 4.
_INV_PIO2 = 6.36619772367581382433e-01
_PIO2_1, _PIO2_2, _PIO2_2T = (1.57079632673412561417e+00, 6.07710050630396597660e-11,
                              2.02226624879595063154e-21)
_SIN = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
        2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_COS = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
        -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)


@njit(inline="always")
def _sincos_kernels(y, yy):
    """fdlibm's ``__kernel_sin`` and ``__kernel_cos`` of ``y + yy``, ``|y| <= pi/4``."""
    z = y * y
    v = z * y
    s = y - ((z * (0.5 * yy - v * (_SIN[1] + z * (_SIN[2] + z * (_SIN[3] + z * (
        _SIN[4] + z * _SIN[5]))))) - yy) - v * _SIN[0])
    hz = 0.5 * z
    c1 = 1.0 - hz
    c = c1 + (((1.0 - c1) - hz) + (z * z * (_COS[0] + z * (_COS[1] + z * (_COS[2] + z * (
        _COS[3] + z * (_COS[4] + z * _COS[5]))))) - y * yy))
    return s, c


@njit(inline="always")
def sincos(x):
    """``(sin x, cos x)`` (libm's under ``FTC_STRICT_MATH``), branch-free so that a loop of it
    over an array vectorises; within one ulp for ``|x| < 2^20 pi / 2`` (``tests/test_fastmath``),
    NaN for a non-finite ``x``."""
    if STRICT:
        return np.sin(x), np.cos(x)
    n = (x * _INV_PIO2 + _ROUND) - _ROUND
    t = x - n * _PIO2_1
    w = n * _PIO2_2
    r = t - w
    w = n * _PIO2_2T - ((t - r) - w)
    y = r - w
    yy = (r - y) - w
    s, c = _sincos_kernels(y, yy)
    q = n - 4.0 * np.floor(n * 0.25)        # n mod 4
    odd = (q == 1.0) | (q == 3.0)
    sn, cs = (c if odd else s), (s if odd else c)
    return (-sn if q >= 2.0 else sn), (-cs if (q == 1.0) | (q == 2.0) else cs)


@njit(inline="always")
def unreduced(x):
    """Whether :func:`sincos` reduces ``x`` by no multiple of pi/2 (``|x| < pi/4``, the
    product rounded as ``sincos`` rounds it): then :func:`sincos_unreduced` gives its bits.
    Always under ``FTC_STRICT_MATH``, where both are libm's."""
    if STRICT:
        return True
    return abs(x) * _INV_PIO2 < 0.5


@njit(inline="always")
def sincos_unreduced(x):
    """:func:`sincos` of an ``x`` for which :func:`unreduced` holds, without the reduction and
    the quadrant's selection, which then change nothing (``y = x``, ``yy = 0``): the same
    bits. libm's under ``FTC_STRICT_MATH``."""
    if STRICT:
        return np.sin(x), np.cos(x)
    return _sincos_kernels(x, 0.0)
