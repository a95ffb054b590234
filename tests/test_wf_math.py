"""fmu_src/common/wf_math.c, the models' elementary functions without libm,
against independent oracles.

- wf_sqrt is bit-identical to the hardware's IEEE 754 square root (numpy's
  sqrt: the sqrtsd instruction) on 10^6 log-uniform points over every
  exponent (subnormals too), on the doubles nearest (y + ulp/2)^2 (where the
  root is closest to a rounding boundary) and nearest y^2, and on the
  special values;
- wf_exp, wf_cos, wf_sin, wf_acos are within 1 ulp of glibc (Python's math
  module calls libm) on >= 10^6 random points spread over their domains
  (cos/sin: up to 1.8e308 and the doubles next to k pi/2) and at the edge
  values (0, -0, tiny,
  subnormal, huge, inf, nan, +-1 for acos, the overflow/underflow limits of
  exp), with the sign of zero results and NaN where C99/Annex F says;
- cos and sin at ~1400 doubles next to multiples k pi/2 (k up to 2^21, and
  the nearest of all doubles to one, where glibc is 8 ulps off)
  equal the correctly rounded exact value (exact rationals, pi to 2^-1600);
- where mpmath is installed, their error against the exact value (mpmath at
  200 bits) is below 0.52 ulp on 2000-3000 points per function (near correct
  rounding; a faithful-only implementation is allowed up to 1 ulp);
- wf_fmin/wf_fmax follow C99 7.12.12 (a NaN argument is ignored), zeros
  ordered as IEEE 754-2019 minimumNumber/maximumNumber;
- wf_ceil_log2 is the smallest s with 2^s >= x, checked in exact rationals;
- every constant of wf_math.c (pi/2 and pi in parts, the Cody-Waite split,
  ln 2, the 2/pi digits) equals its value recomputed here from pi and ln 2 in
  exact integer arithmetic (Machin's formula; 2 atanh(1/3));
- wf_math.c alone compiles with -std=c99 -Wall -Wextra -Wpedantic -Werror and
  needs only frexp and ldexp from the C library (no libm).

The library under test is wf_math.c compiled alone, with a small loop shim
(written here) so that numpy arrays cross ctypes in one call.
"""

from __future__ import annotations

import ctypes
import functools
import math
import re
import shutil
import subprocess
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from wingflap.fmus import native as build_native

WF_MATH = build_native.FMU_SRC / "common" / "wf_math.c"
FUNCS = ("sqrt", "exp", "cos", "sin", "acos")
N = 10**6
RNG_SEED = 20261216

SHIM = """
#include "wf_math.h"
#define VEC(f) void vec_##f(long n, const double *x, double *y) \\
    { long i; for (i = 0; i < n; i++) y[i] = wf_##f(x[i]); }
VEC(sqrt) VEC(exp) VEC(cos) VEC(sin) VEC(acos)
double call_fmin(double a, double b) { return wf_fmin(a, b); }
double call_fmax(double a, double b) { return wf_fmax(a, b); }
int call_ceil_log2(double x) { return wf_ceil_log2(x); }
"""

STRICT = ["-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]


def _cc() -> str:
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if not cc:
        pytest.skip("no C compiler")
    return cc


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    """wf_math.c + the loop shim, as a shared library for ctypes (no -lm)."""
    d = tmp_path_factory.mktemp("wf_math")
    (d / "shim.c").write_text(SHIM)
    out = d / "libwf_math_test.so"
    subprocess.run(
        [_cc(), *STRICT, f"-I{WF_MATH.parent}", str(WF_MATH), str(d / "shim.c"), "-o", str(out)],
        check=True,
        capture_output=True,
        text=True,
    )
    lib = ctypes.CDLL(str(out))
    for f in FUNCS:
        getattr(lib, f"vec_{f}").argtypes = [ctypes.c_long, ctypes.c_void_p, ctypes.c_void_p]
    for f in ("call_fmin", "call_fmax"):
        getattr(lib, f).argtypes = [ctypes.c_double, ctypes.c_double]
        getattr(lib, f).restype = ctypes.c_double
    lib.call_ceil_log2.argtypes = [ctypes.c_double]
    lib.call_ceil_log2.restype = ctypes.c_int
    return lib


def wf(lib, name: str, x) -> np.ndarray:
    x = np.ascontiguousarray(x, dtype=np.float64)
    y = np.empty_like(x)
    getattr(lib, f"vec_{name}")(x.size, x.ctypes.data, y.ctypes.data)
    return y


def _glibc_scalar(name: str):
    f = getattr(math, name)

    def g(v):
        try:
            return f(v)
        except OverflowError:  # math raises where C returns HUGE_VAL
            return math.inf
        except ValueError:  # ... and where C returns NaN
            return math.nan

    return g


def glibc(name: str, x) -> np.ndarray:
    """libm's function through Python's math module (numpy's own SIMD
    versions of exp/sin/cos are not glibc's)."""
    with np.errstate(over="ignore", invalid="ignore"):  # inf/nan results are intended here
        return np.frompyfunc(_glibc_scalar(name), 1, 1)(np.asarray(x, dtype=np.float64)).astype(np.float64)


def ulp_distance(a, b) -> np.ndarray:
    """Number of doubles between a and b (0 for equal values, -0 == +0, and
    for two NaNs; huge for NaN against a number)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)

    def ordered(v):
        i = v.view(np.int64)
        return np.where(i < 0, -(i & np.int64(0x7FFFFFFFFFFFFFFF)), i)

    d = np.abs(ordered(a) - ordered(b))
    na, nb = np.isnan(a), np.isnan(b)
    return np.where(na & nb, 0, np.where(na | nb, np.iinfo(np.int64).max, d))


def rng():
    return np.random.default_rng(RNG_SEED)


def log_uniform(g, lo_exp, hi_exp, n, signed=True):
    x = 2.0 ** g.uniform(lo_exp, hi_exp, n)
    return x * g.choice([-1.0, 1.0], n) if signed else x


EDGES = [
    0.0,
    -0.0,
    5e-324,
    -5e-324,
    2.2250738585072014e-308,
    -2.2250738585072014e-308,
    1e-300,
    1e-20,
    2.0**-27,
    2.0**-26,
    1e-8,
    0.5,
    1.0,
    -1.0,
    2.0,
    1e10,
    1e300,
    1.7976931348623157e308,
    -1.7976931348623157e308,
    math.inf,
    -math.inf,
    math.nan,
]


# ------------------------------------------------------------ build, symbols


def _undefined(so: Path) -> set:
    nm = subprocess.run(["nm", "-D", "--undefined-only", str(so)], check=True, capture_output=True, text=True).stdout
    return {ln.split()[-1].split("@")[0] for ln in nm.splitlines() if ln.split()[:1] == ["U"]}


def test_wf_math_compiles_strictly_and_needs_only_frexp_and_ldexp(lib, tmp_path):
    """At -O2 (the fixture: -std=c99 -Wall -Wextra -Wpedantic -Werror) and at
    -O0 (where a builtin such as fabs or signbit could become a call)."""
    if not shutil.which("nm"):
        pytest.skip("no nm (binutils)")
    assert _undefined(Path(lib._name)) <= {"frexp", "ldexp"}
    out = tmp_path / "wf_math_O0.so"
    subprocess.run([_cc(), *STRICT, "-O0", str(WF_MATH), "-o", str(out)], check=True, capture_output=True, text=True)
    assert _undefined(out) <= {"frexp", "ldexp"}


# ------------------------------------------------------------------- sqrt


def test_sqrt_is_bit_identical_to_the_hardware_square_root(lib):
    g = rng()
    x = np.concatenate(
        [
            log_uniform(g, -1074, 1024, N, signed=False),
            g.uniform(0.0, 4.0, 10**5),
            np.arange(1.0, 10**4 + 1) ** 2,  # perfect squares
            np.array([abs(v) for v in EDGES if not math.isnan(v)] + [-1.0, -5e-324, -math.inf, math.nan]),
            -log_uniform(g, -1074, 1024, 1000, signed=False),  # negative: NaN
        ]
    )
    with np.errstate(invalid="ignore"):
        ref = np.sqrt(x)
    got = wf(lib, "sqrt", x)
    same = (got.view(np.int64) == ref.view(np.int64)) | (np.isnan(got) & np.isnan(ref))
    assert same.all(), list(zip(x[~same][:5], got[~same][:5], ref[~same][:5]))
    assert math.copysign(1.0, wf(lib, "sqrt", [-0.0])[0]) == -1.0  # sqrt(-0) = -0


def test_sqrt_rounds_correctly_next_to_the_rounding_boundaries(lib):
    """x nearest (y + ulp(y)/2)^2 has its root within ~2^-106 of a midpoint
    between two doubles: the hard cases for the rounding decision; and the
    doubles next to y^2."""
    g = rng()
    ys = np.concatenate([g.uniform(1.0, 2.0, 3000), 2.0 ** g.uniform(-500, 500, 3000)])
    xs = []
    for y in ys:
        for root in (Fraction(y) + Fraction(math.ulp(y)) / 2, Fraction(y)):
            v = float(root * root)  # the double nearest root^2
            xs += [v, np.nextafter(v, math.inf), np.nextafter(v, 0.0)]
    x = np.array(xs)
    got, ref = wf(lib, "sqrt", x), np.sqrt(x)
    assert (got.view(np.int64) == ref.view(np.int64)).all()


# --------------------------------------------------- exp, cos, sin, acos


@functools.lru_cache(maxsize=1)
def _domains_cached():
    return _domains(rng())


def _domains(g):
    reduction = []
    # the doubles next to k pi/2 for k up to 2^21 (both reduction paths)
    for k in np.unique(np.concatenate([np.arange(1, 200), g.integers(1, 2**21, 3000)])):
        v = float(Fraction(int(k)) * PI_FRAC / 2)
        reduction += [v, np.nextafter(v, 0), np.nextafter(v, math.inf), -v]
    reduction += [1.6e6, np.nextafter(1.6e6, 0), 0.7853981633974483, np.nextafter(0.7853981633974483, 1)]
    trig = [
        g.uniform(-10, 10, N // 4),
        g.uniform(-1e5, 1e5, N // 4),
        log_uniform(g, -30, 21, N // 4),
        log_uniform(g, 21, 1024, N // 4),
        np.array(reduction),
    ]
    return {
        "exp": [
            g.uniform(-746, 710, N // 2),
            g.uniform(-1, 1, N // 4),
            log_uniform(g, -60, 0, N // 8),
            g.uniform(-745.2, -708, N // 8),  # subnormal results
            np.array(
                [
                    709.782712893384,
                    np.nextafter(709.782712893384, 800),
                    -745.1332191019411,
                    -745.1332191019412,
                    -708.3964185322641,
                    1e-300,
                    -1e-300,
                    745.0,
                    -746.0,
                    math.log(2),
                    -math.log(2),
                    100 * math.log(2),
                ]
            ),
        ],
        "acos": [
            g.uniform(-1, 1, N // 2),
            log_uniform(g, -60, 0, N // 4),
            1 - 2.0 ** g.uniform(-53, -1, N // 8),
            -1 + 2.0 ** g.uniform(-53, -1, N // 8),
            np.array(
                [
                    0.5,
                    -0.5,
                    np.nextafter(0.5, 1),
                    np.nextafter(-0.5, -1),
                    1 - 2.0**-53,
                    -1 + 2.0**-53,
                    1.0 + 2.0**-52,
                    -1.0 - 2.0**-52,
                    2.0,
                    -1e300,
                ]
            ),
        ],
        "cos": trig,
        "sin": trig,
    }


@pytest.mark.parametrize("name", ["exp", "cos", "sin", "acos"])
def test_within_one_ulp_of_glibc(lib, name):
    x = np.concatenate(_domains_cached()[name] + [np.array(EDGES)])
    assert x.size >= N
    got, ref = wf(lib, name, x), glibc(name, x)
    d = ulp_distance(got, ref)
    worst = np.argsort(-d)[:5]
    assert d.max() <= 1, [(x[i], got[i], ref[i], int(d[i])) for i in worst]
    # the two libraries agree exactly on all but a few per mille
    assert np.mean(d > 0) < 0.005, np.mean(d > 0)


@pytest.mark.parametrize(
    "name,x,expected",
    [
        ("exp", 0.0, 1.0),
        ("exp", -0.0, 1.0),
        ("exp", math.inf, math.inf),
        ("exp", -math.inf, 0.0),
        ("exp", 710.0, math.inf),
        ("exp", -746.0, 0.0),
        ("exp", -745.1332191019411, 5e-324),
        ("cos", 0.0, 1.0),
        ("cos", -0.0, 1.0),
        ("cos", math.inf, math.nan),
        ("cos", -math.inf, math.nan),
        ("sin", 0.0, 0.0),
        ("sin", -0.0, -0.0),
        ("sin", 5e-324, 5e-324),
        ("sin", -5e-324, -5e-324),
        ("sin", math.inf, math.nan),
        ("sin", -math.inf, math.nan),
        ("acos", 1.0, 0.0),
        ("acos", -1.0, math.pi),
        ("acos", 0.0, math.pi / 2),
        ("acos", -0.0, math.pi / 2),
        ("acos", 1.0000000000000002, math.nan),
        ("acos", -math.inf, math.nan),
        *[(f, math.nan, math.nan) for f in FUNCS],
    ],
)
def test_special_values(lib, name, x, expected):
    """C99 Annex F values, signs of zeros included."""
    y = wf(lib, name, [x])[0]
    if math.isnan(expected):
        assert math.isnan(y)
    else:
        assert y == expected and math.copysign(1, y) == math.copysign(1, expected), (x, y)


def test_error_against_the_exact_value_is_near_half_an_ulp(lib):
    """mpmath at 200 bits as the exact value: max error < 0.52 ulp (glibc's own
    is ~0.5; 1 ulp would still be faithful)."""
    mpmath = pytest.importorskip("mpmath")
    mpmath.mp.prec = 200
    g = rng()
    cases = {
        "exp": (mpmath.exp, np.concatenate([g.uniform(-700, 700, 1000), g.uniform(-1, 1, 1000)])),
        "cos": (mpmath.cos, np.concatenate([g.uniform(-10, 10, 1000), log_uniform(g, 21, 1000, 500)])),
        "sin": (mpmath.sin, np.concatenate([g.uniform(-10, 10, 1000), log_uniform(g, 21, 1000, 500)])),
        "acos": (mpmath.acos, g.uniform(-1, 1, 2000)),
    }
    for name, (f, x) in cases.items():
        y = wf(lib, name, x)
        worst = 0.0
        for xi, yi in zip(x.tolist(), y.tolist()):
            t = f(mpmath.mpf(xi))
            _, e = mpmath.frexp(t)  # t = m 2^e, m in [0.5, 1): ulp = 2^(e-53)
            worst = max(worst, float(abs(mpmath.mpf(yi) - t) / mpmath.mpf(2) ** max(int(e) - 53, -1074)))
        assert worst < 0.52, (name, worst)


# the double nearest a multiple of pi/2 (|x - n pi/2| = 4.7e-19; Muller,
# "Elementary Functions", ch. 11, after Kahan and McDonald): glibc 2.36's cos
# is 8 ulps off there (-4.68716592425462e-19 for -4.6871659242546276e-19)
WORST_REDUCTION = 6381956970095103.0 * 2.0**797


def _near_multiples_of_pio2(g) -> np.ndarray:
    xs = [WORST_REDUCTION, -WORST_REDUCTION]
    ks = np.concatenate([np.arange(1, 64), g.integers(64, 2**21, 400)])
    for k in ks.tolist():  # both reduction paths (the switch is at 1.6e6)
        v = float(Fraction(k) * PI_FRAC / 2)
        xs += [v, float(np.nextafter(v, 0)), float(np.nextafter(v, math.inf))]
    return np.array(xs)


def _exact_sin_cos(x: float, pi: Fraction) -> tuple[float, float]:
    """sin x and cos x rounded to nearest, for x within 2^-20 of a multiple of
    pi/2: r = x - n pi/2 with pi to 2^-256 (below 2^22, where n pi/2 is then
    good to 2^-234 and |r| > 2^-60) or to 2^-1600, then the Taylor series of
    r in rationals (to r^5 and r^4: the rest < 2^-120 relative)."""
    q = Fraction(x)
    n = round(q / (pi / 2))
    r = q - n * pi / 2
    assert abs(r) < Fraction(1, 2**20)
    s = r - r**3 / 6 + r**5 / 120
    c = 1 - r**2 / 2 + r**4 / 24
    sin, cos = [(s, c), (c, -s), (-s, -c), (-c, s)][n % 4]
    return float(sin), float(cos)


def test_cos_sin_next_to_multiples_of_pio2_against_the_exact_value(lib):
    """The arguments that cancel most in the reduction, each against its
    exact value: correctly rounded (the reduction keeps 70+ bits of r)."""
    x = _near_multiples_of_pio2(rng())
    pi_256 = Fraction(_PI >> (BITS - 256), 1 << 256)  # enough below 2^22 (|r| > 2^-60)
    exact = np.array([_exact_sin_cos(v, PI_FRAC if abs(v) > 2**22 else pi_256) for v in x.tolist()])
    for j, name in enumerate(("sin", "cos")):
        got = wf(lib, name, x)
        bad = got != exact[:, j]
        assert not bad.any(), list(zip(x[bad][:5], got[bad][:5], exact[bad, j][:5]))
    assert wf(lib, "cos", [WORST_REDUCTION])[0] == -4.6871659242546276e-19


# -------------------------------------------------------------- fmin/fmax


@pytest.mark.parametrize(
    "a,b,lo,hi",
    [
        (1.0, 2.0, 1.0, 2.0),
        (2.0, 1.0, 1.0, 2.0),
        (-1.0, 1.0, -1.0, 1.0),
        (3.0, 3.0, 3.0, 3.0),
        (math.nan, 1.0, 1.0, 1.0),
        (1.0, math.nan, 1.0, 1.0),
        (math.nan, -math.inf, -math.inf, -math.inf),
        (math.inf, -math.inf, -math.inf, math.inf),
        (5e-324, 0.0, 0.0, 5e-324),
        (-0.0, 0.0, -0.0, 0.0),
        (0.0, -0.0, -0.0, 0.0),
        (-0.0, -0.0, -0.0, -0.0),
    ],
)
def test_fmin_fmax(lib, a, b, lo, hi):
    for f, want in (("call_fmin", lo), ("call_fmax", hi)):
        y = getattr(lib, f)(a, b)
        assert y == want and math.copysign(1, y) == math.copysign(1, want), (f, a, b, y)
    assert math.isnan(lib.call_fmin(math.nan, math.nan)) and math.isnan(lib.call_fmax(math.nan, math.nan))


# -------------------------------------------------------------- ceil_log2


def test_ceil_log2_is_exact(lib):
    g = rng()
    xs = [5e-324, 2.2250738585072014e-308, 1.7976931348623157e308, 1.0, 0.5, 3.0, 0.75]
    for k in range(-1074, 1024, 7):
        p = math.ldexp(1.0, k)
        xs += [p, np.nextafter(p, math.inf), np.nextafter(p, 0.0)]
    xs += list(log_uniform(g, -1074, 1024, 2000, signed=False))
    for x in xs:
        x = float(x)
        if not (0 < x < math.inf):
            continue
        s = lib.call_ceil_log2(x)
        q = Fraction(x)
        assert Fraction(2) ** s >= q > Fraction(2) ** (s - 1), (x, s)
    for bad in (0.0, -1.0, math.inf, math.nan):  # outside the contract: 0, no crash
        assert lib.call_ceil_log2(bad) == 0


# -------------------------------------------------------------- constants


def _pi_ln2_fixed(bits: int) -> tuple[int, int]:
    """floor-ish(pi 2^bits), floor-ish(ln 2 2^bits) (error a few units in the
    last place): Machin's pi/4 = 4 atan(1/5) - atan(1/239), ln 2 = 2 atanh(1/3)."""
    one = 1 << (bits + 20)

    def series(n, alternating):
        x = one // n
        s, k, sign = x, 1, -1 if alternating else 1
        while x:
            x //= n * n
            s += sign * (x // (2 * k + 1))
            sign = -sign if alternating else 1
            k += 1
        return s

    pi = 4 * (4 * series(5, True) - series(239, True))
    ln2 = 2 * series(3, False)
    return pi >> 20, ln2 >> 20


BITS = 1600
_PI, _LN2 = _pi_ln2_fixed(BITS)
PI_FRAC = Fraction(_PI, 1 << BITS)
LN2_FRAC = Fraction(_LN2, 1 << BITS)


def _round(q: Fraction, bits: int = 53, truncate: bool = False) -> Fraction:
    e = q.numerator.bit_length() - q.denominator.bit_length()
    while Fraction(2) ** e > abs(q):
        e -= 1
    while Fraction(2) ** (e + 1) <= abs(q):
        e += 1
    scale = Fraction(2) ** (bits - 1 - e)
    return Fraction(math.floor(q * scale) if truncate else round(q * scale)) / scale


def _c_constants() -> dict:
    text = WF_MATH.read_text()
    consts = {
        m.group(1): Fraction(float.fromhex(m.group(2)))
        for m in re.finditer(r"static const double (\w+) = (0x[0-9a-fA-Fp.+-]+);", text)
    }
    block = text[text.index("BEGIN TWO_OVER_PI") : text.index("END TWO_OVER_PI")]
    consts["TWO_OVER_PI"] = [int(h, 16) for h in re.findall(r"0x([0-9A-F]{6})", block)]
    return consts


def test_constants_equal_their_values_from_exact_pi_and_ln2():
    c = _c_constants()
    pio2 = PI_FRAC / 2
    assert c["PIO2_H"] == _round(pio2) and c["PIO2_L"] == _round(pio2 - c["PIO2_H"])
    assert c["PI_H"] == _round(PI_FRAC) and c["PI_L"] == _round(PI_FRAC - c["PI_H"])
    assert c["INV_PIO2"] == _round(1 / pio2)
    parts = []
    for _ in range(3):  # Cody-Waite: 33-bit truncations
        parts.append(_round(pio2 - sum(parts), 33, truncate=True))
    parts.append(_round(pio2 - sum(parts)))
    assert [c[f"PIO2_C{i}"] for i in (1, 2, 3, 4)] == parts
    assert abs(sum(parts) - pio2) < Fraction(1, 2**152)
    assert c["LN2_H"] == _round(LN2_FRAC, 42) and c["LN2_L"] == _round(LN2_FRAC - c["LN2_H"])
    assert c["INV_LN2"] == _round(1 / LN2_FRAC)
    digits = c["TWO_OVER_PI"]
    n = len(digits)
    # the reduction reads digits up to a + 11, a = floor(971 / 24) for the
    # largest double (2^971 times a 53-bit integer)
    assert 971 // 24 + 11 < n, "too few digits of 2/pi for the largest double"
    assert int(sum(d << (24 * (n - 1 - i)) for i, d in enumerate(digits))) == math.floor(2 / PI_FRAC * 2 ** (24 * n))
