"""tanh, sech, sin, exp, sigmoid and softplus written in plain arithmetic, so that they vectorize.

The closed loop evaluates about 130 transcendental functions per run and step (the
hidden layers' tanh and the plant's tanh, sin, sech). Numba lowers ``math.tanh`` and
friends to scalar libm calls that stop LLVM from vectorizing the loop across runs and cost
7–11 ns each; these versions are branch-free polynomial evaluations (a few selects at the
edges), which LLVM turns into SIMD code. Every kernel — per-run and batched alike — uses
them, so both kernels stay bit-identical.

Accuracy: :data:`ULP_BOUNDS` holds each function's largest error in units in the last
place of the exact value (for a subnormal result, units of 2⁻¹⁰⁷⁴), as
tests/kernels/test_elementary.py measures it against 64-bit-mantissa libm over about 10⁶
arguments spread over the function's whole domain, rounded up to a whole ulp (the test
fails if the measured maximum rounds up to anything else). NaN gives NaN everywhere; ±0
keeps its sign in tanh, sin and expm1.

Methods (classic Cody–Waite range reduction, polynomials on the reduced range):

- expm1 / exp on x ≤ 0: x = k·ln2 + r, |r| ≤ ln2/2, expm1(r) = r + r·c/(2 − c) with
  fdlibm's degree-5 Remez polynomial in r² for c (error < 2⁻⁵⁹; it replaced a Taylor series
  to r¹³ that cost 30 % more), 2^k built from its bits (no table: a data-dependent load
  would stop LLVM from vectorizing the loops around it); expm1(x) = 2^k·expm1(r) + (2^k − 1),
  −1 below x = −708 (it rounds to −1 from x ≈ −37.4 on). exp builds 2^(k+64) instead,
  always a normal number, and multiplies by 2⁻⁶⁴ last, so that results below 2⁻¹⁰²² come
  out subnormal (correctly, but for one double rounding) and below x ≈ −745.13 round to 0;
  for a normal result the two power-of-two scalings are exact and change no bit.
- tanh(x) = −expm1(−2|x|) / (2 + expm1(−2|x|)) with the sign of x: no cancellation anywhere.
- sech(x) = 2e^{−|x|} / (1 + e^{−2|x|}), with e^{−|x|} scaled by 2⁶⁴ like exp, so that
  sech is subnormal, not 0, for 708 < |x| < 745.8.
- sigmoid(x) = 1 / (1 + e^{−x}) as 1 / (1 + t) for x ≥ 0 and t / (1 + t) below, with
  t = e^{−|x|} (no overflow, no cancellation).
- log1p_unit(t) = ln(1 + t) for 0 ≤ t ≤ 1 (fdlibm's log1p on this range): u = 1 + t, whose
  rounding error c = t − (u − 1) is exact, then ln u = k·ln 2 + ln(1 + f) with f = u − 1 or
  u/2 − 1 (both exact, |f| < 0.42) by fdlibm's degree-14 polynomial in s = f/(2 + f), and
  c/u added for the rounding of u.
- softplus(x) = ln(1 + e^x) = max(x, 0) + log1p_unit(e^{−|x|}).
- sin(x): x = k·π/2 + r with π/2 split in three parts of 31, 32 and 53 significant bits,
  then the sine or cosine series of r by k mod 4. For |x| ≤ :data:`SIN_MAX_ARG` = 2²¹
  (|k| < 2²¹), k times the first and second part is exact, and so is x − k·(first part):
  r = x − k·π/2 but for a relative rounding of 2⁻⁵³ and an absolute error under 2⁻⁹⁹,
  which leaves sin within 1.1 ulp even at the doubles nearest the multiples of π/2 (the
  test scans all of them). A live run stays far inside (a state past ‖x‖ = 10⁶ has diverged; the
  reference's sin(ω t) has ω t < 10⁴). Past 2²¹, and for ±inf, sin returns NaN rather
  than a wrongly reduced value.
"""

from __future__ import annotations

import math

from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from resnet_mc.kernels._jit import jit

#: Largest error of each function in ulp of the exact value, as the test measures it.
ULP_BOUNDS: dict[str, int] = {
    "tanh": 3,
    "sech": 3,
    "sin": 3,
    "expm1_negative": 2,
    "exp_negative": 1,
    "sigmoid": 3,
    "log1p_unit": 1,
    "softplus": 2,
}

#: sin(x) is reduced exactly up to this |x| and is NaN beyond it.
SIN_MAX_ARG = 2.0**21

#: expm1 is −1 below this (e^x is not a normal double there).
_EXPM1_FLOOR = -708.0
#: exp and sech clamp their argument here: e^−746 < 2⁻¹⁰⁷⁵ rounds to 0.
_EXP_FLOOR = -746.0
#: exp and sech build 2^(k + _EXP_SHIFT), normal for k ≥ −1076, then scale back.
_EXP_SHIFT = 64
_EXP_UNSHIFT = 2.0**-_EXP_SHIFT


@intrinsic
def _float64_from_bits(typingctx, bits):
    """Reinterpret an int64 as the float64 with the same bits (an LLVM bitcast)."""
    if bits != types.int64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], ir.DoubleType())

    return types.float64(types.int64), codegen

_INV_LN2 = 1.4426950408889634
_LN2_HI = 0.6931471806019545  # ln 2 rounded to 29 significant bits: k·_LN2_HI is exact
_LN2_LO = -4.2009150726810846e-11
# Remez coefficients of R(r²) = r·(e^r + 1)/(e^r − 1) = 2 + P1 r² + … + P5 r¹⁰ on
# |r| ≤ ln2/2, error below 2⁻⁵⁹ (fdlibm / FreeBSD msun e_exp.c)
_P1 = 1.66666666666666019037e-01
_P2 = -2.77777777770155933842e-03
_P3 = 6.61375632143793436117e-05
_P4 = -1.65339022054652515390e-06
_P5 = 4.13813679705723846039e-08

_SQRT2 = 1.4142135623730951
_LN2_HI_LOG = 6.93147180369123816490e-01  # fdlibm e_log.c: ln 2 in two parts
_LN2_LO_LOG = 1.90821492927058770002e-10
# fdlibm e_log.c: ln(1 + f) = f − f²/2 + s·(f²/2 + R(s²)), R(z) = Lg1 z + … + Lg7 z⁷
_LG1 = 6.666666666666735130e-01
_LG2 = 3.999999999940941908e-01
_LG3 = 2.857142874366239149e-01
_LG4 = 2.222219843214978396e-01
_LG5 = 1.818357216161805012e-01
_LG6 = 1.531383769920937332e-01
_LG7 = 1.479819860511658591e-01

_TWO_OVER_PI = 0.6366197723675814
_PIO2_1 = 1.5707963267341256  # π/2 in three parts of 31, 32 and 53 significant bits
_PIO2_2 = 6.077100506303966e-11
_PIO2_3 = 2.0222662487959506e-21
# sine series: (-1)^j / (2j+1)!, j = 1 … 8
_S3 = -0.16666666666666666
_S5 = 0.008333333333333333
_S7 = -0.0001984126984126984
_S9 = 2.7557319223985893e-06
_S11 = -2.505210838544172e-08
_S13 = 1.6059043836821613e-10
_S15 = -7.647163731819816e-13
_S17 = 2.8114572543455206e-15
# cosine series: (-1)^j / (2j)!, j = 2 … 8
_C4 = 0.041666666666666664
_C6 = -0.001388888888888889
_C8 = 2.48015873015873e-05
_C10 = -2.755731922398589e-07
_C12 = 2.08767569878681e-09
_C14 = -1.1470745597729725e-11
_C16 = 4.779477332387385e-14


@jit
def _reduce_exp(x, floor, shift):
    """x (≤ 0) = k·ln2 + r: returns (2^(k + shift), expm1(r)); x is clamped to ``floor``.

    expm1(r) = r + r·c/(2 − c) with c = r − r²·(P1 + … + P5 r⁸), fdlibm's form: one short
    polynomial and a division instead of a long Taylor series. ``floor`` and ``shift`` are
    constants at every call site, and LLVM folds them in.
    """
    x = max(x, floor)  # Python's max keeps a NaN first argument, so NaN stays NaN
    kf = math.floor(x * _INV_LN2 + 0.5)
    r = (x - kf * _LN2_HI) - kf * _LN2_LO
    z = r * r
    p = _P5
    p = p * z + _P4
    p = p * z + _P3
    p = p * z + _P2
    p = p * z + _P1
    c = r - z * p
    return _float64_from_bits((int(kf) + 1023 + shift) << 52), r + r * c / (2.0 - c)


@jit
def _expm1_negative(x):
    """e^x − 1 for x ≤ 0, but +0 at −0 (what tanh needs: it takes the sign from x)."""
    s, q = _reduce_exp(x, _EXPM1_FLOOR, 0)
    return -1.0 if x < _EXPM1_FLOOR else s * q + (s - 1.0)


@jit
def expm1_negative(x):
    """e^x − 1 for x ≤ 0 (−1 below −708, ±0 at ±0, NaN at NaN). Not meant for x > 0."""
    return x if x == 0.0 else _expm1_negative(x)


@jit
def exp_negative(x):
    """e^x for x ≤ 0, subnormal results included (0 below ≈ −745.13). Not meant for x > 0."""
    s, q = _reduce_exp(x, _EXP_FLOOR, _EXP_SHIFT)
    return (s + s * q) * _EXP_UNSHIFT


@jit
def tanh(x):
    """tanh(x) = −expm1(−2|x|) / (2 + expm1(−2|x|)) with the sign of x."""
    m = _expm1_negative(-2.0 * abs(x))
    return math.copysign(-m / (2.0 + m), x)


@jit
def sech(x):
    """sech(x) = 1 / cosh(x) = 2e^{−|x|} / (1 + e^{−2|x|}), subnormal for 708 < |x| < 745.8."""
    s, q = _reduce_exp(-abs(x), _EXP_FLOOR, _EXP_SHIFT)
    scaled = s + s * q  # 2⁶⁴·e^{−|x|}, a normal number
    t = scaled * _EXP_UNSHIFT
    # 2e^{−|x|} rounds once, subnormal or not; where it is subnormal, 1 + t² is 1
    return scaled * (2.0 * _EXP_UNSHIFT) / (1.0 + t * t)


@jit
def sin(x):
    """sin(x) for |x| ≤ 2²¹ by three-part π/2 reduction and the sine/cosine series; else NaN."""
    kf = math.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - kf * _PIO2_1) - kf * _PIO2_2) - kf * _PIO2_3
    r2 = r * r
    ps = _S17
    ps = ps * r2 + _S15
    ps = ps * r2 + _S13
    ps = ps * r2 + _S11
    ps = ps * r2 + _S9
    ps = ps * r2 + _S7
    ps = ps * r2 + _S5
    ps = ps * r2 + _S3
    sine = r + r * r2 * ps
    pc = _C16
    pc = pc * r2 + _C14
    pc = pc * r2 + _C12
    pc = pc * r2 + _C10
    pc = pc * r2 + _C8
    pc = pc * r2 + _C6
    pc = pc * r2 + _C4
    cosine = (1.0 - 0.5 * r2) + r2 * r2 * pc
    quadrant = int(kf) & 3
    v = cosine if quadrant & 1 else sine
    v = -v if quadrant & 2 else v
    # −0 would come out +0 (r·r²·p is +0); past the exact range, ±inf and NaN give NaN
    return x if x == 0.0 else (v if abs(x) <= SIN_MAX_ARG else math.nan)


@jit
def sigmoid(x):
    """1 / (1 + e^{−x}): 1 / (1 + t) for x ≥ 0, t / (1 + t) below, t = e^{−|x|}."""
    t = exp_negative(-abs(x))
    return (1.0 if x >= 0.0 else t) / (1.0 + t)


@jit
def log1p_unit(t):
    """ln(1 + t) for 0 ≤ t ≤ 1 (fdlibm's log1p there; see the module docstring)."""
    u = 1.0 + t
    c = (t - (u - 1.0)) / u  # the rounding error of 1 + t, relative to u
    big = u > _SQRT2
    f = u * 0.5 - 1.0 if big else u - 1.0
    k = 1.0 if big else 0.0
    s = f / (2.0 + f)
    z = s * s
    w = z * z
    r = z * (_LG1 + w * (_LG3 + w * (_LG5 + w * _LG7))) + w * (_LG2 + w * (_LG4 + w * _LG6))
    hfsq = 0.5 * f * f
    return k * _LN2_HI_LOG - ((hfsq - (s * (hfsq + r) + (k * _LN2_LO_LOG + c))) - f)


@jit
def softplus(x):
    """ln(1 + e^x) = max(x, 0) + ln(1 + e^{−|x|}), without overflow."""
    return max(x, 0.0) + log1p_unit(exp_negative(-abs(x)))
