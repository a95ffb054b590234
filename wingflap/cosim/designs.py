"""The points of a sweep: every combination of the swept values (``grid``), a
sampling design over their ranges (``random``, ``lhs``, ``sobol`` from
:mod:`scipy.stats.qmc`, reproducible by ``seed``), or an explicit table of
points (``points = [...]``).  The one-parameter form of ``[sweep]`` is a grid
of one parameter.

A point is a tuple of raw values as written (numbers, strings with a unit or
relative to V_F, "0.95 V_F"), one per swept parameter; the variants resolve
them (wingflap.cosim.variants).  A sampled value is written with 6
significant digits in the unit of its range (so its label is the exact value
run).  Errors are ScenarioErrors naming the key.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from wingflap import units as _units
from wingflap.cosim.targets import ScenarioError, targets


@dataclass
class Sweep:
    names: list  # swept parameters: "var" (shared) or "inst.var"
    labels: list  # their names in labels and columns
    points: list  # [tuple of raw values, one per name]
    design: str = "grid"

    @property
    def parameter(self) -> str:
        """The first swept parameter (the only one of a one-parameter sweep)."""
        return self.names[0]

    @property
    def label(self) -> str:
        return self.labels[0]

    @property
    def values(self) -> list:
        """The first parameter's value of every point."""
        return [p[0] for p in self.points]


def build(file, spec, fmus: dict, n_cases: int = 1) -> Sweep | None:
    """The Sweep of a validated [sweep] table (format.SweepSpec), checked against the FMUs."""
    if spec is None:
        return None
    if spec.parameter is not None:
        ranges = {spec.parameter: spec}
        keys = {spec.parameter: "sweep"}
        labels = [spec.label or spec.parameter]
    elif spec.parameters is not None:
        ranges = dict(spec.parameters)
        keys = {n: f"sweep.parameters.{n}" for n in ranges}
        labels = [r.label or n for n, r in ranges.items()]
    else:
        names = list(spec.points[0])
        ranges, keys, labels = None, {n: f"sweep.points[0].{n}" for n in names}, names
    names = list(ranges) if ranges is not None else list(spec.points[0])
    seen = {}
    for n in names:  # "V" and "plant.V" are one parameter swept twice
        key = keys[n] if spec.parameter is None else "sweep.parameter"
        for t in targets(file, key, fmus, n):
            if t in seen:
                raise ScenarioError(file, keys[n], f"{t[0]}.{t[1]} is swept twice (by {seen[t]!r} and {n!r})")
            seen[t] = n
    # count before making any point: a typo must not allocate a billion tuples
    if ranges is None:
        count = len(spec.points)
    elif spec.design == "grid":
        for n, r in ranges.items():
            if r.values is None and r.num is None:
                raise ScenarioError(
                    file, keys[n] + ".num", "missing (a grid needs num evenly spaced values, or values = [...])"
                )
        count = math.prod(len(r.values) if r.values is not None else r.num for r in ranges.values())
    else:
        for n, r in ranges.items():
            if r.values is not None:
                raise ScenarioError(
                    file,
                    keys[n] + ".values",
                    f'a list is for design = "grid" only; the {spec.design} design needs a range (from, to)',
                )
            if r.num is not None:
                raise ScenarioError(
                    file,
                    keys[n] + ".num",
                    f"the {spec.design} design takes samples = N for all parameters, not num per parameter",
                )
        count = spec.samples
    runs = count * max(1, n_cases)
    if runs > spec.max_runs:
        raise ScenarioError(
            file,
            "sweep",
            f"{runs} runs ({max(1, n_cases)} case(s) x {count} points) is more "
            f"than max_runs = {spec.max_runs}: raise [sweep] max_runs if you mean it",
        )
    if ranges is None:
        points = [tuple(p[n] for n in names) for p in spec.points]
    elif spec.design == "grid":
        axes = [
            list(r.values)
            if r.values is not None
            else _spaced(file, keys[n], r.start, r.to, np.linspace(0.0, 1.0, r.num), exact_ends=True)
            for n, r in ranges.items()
        ]
        points = list(itertools.product(*axes))
    else:
        u = unit_samples(spec.design, len(names), spec.samples, spec.seed)
        cols = [_spaced(file, keys[n], r.start, r.to, u[:, j]) for j, (n, r) in enumerate(ranges.items())]
        points = list(zip(*cols))
    return Sweep(names, labels, points, spec.design if ranges is not None else "points")


def unit_samples(design: str, d: int, n: int, seed: int) -> np.ndarray:
    """n points in [0, 1)^d: random (numpy's default generator), lhs or sobol (scipy.stats.qmc,
    scrambled); the same seed gives the same points."""
    from scipy.stats import qmc

    if design == "random":
        return np.random.default_rng(seed).random((n, d))
    if design == "lhs":
        return qmc.LatinHypercube(d=d, rng=np.random.default_rng(seed)).random(n)
    if design == "sobol":
        import warnings

        with warnings.catch_warnings():  # n not a power of 2 loses balance, not validity
            warnings.simplefilter("ignore", UserWarning)
            return qmc.Sobol(d=d, scramble=True, rng=np.random.default_rng(seed)).random(n)
    raise ValueError(f"unknown design {design!r}")


def _spaced(file, key, lo, hi, fractions, exact_ends: bool = False) -> list:
    """Raw values lo + f (hi - lo) for f in fractions; 'k V_F' stays relative to V_F, a
    quantity stays in lo's unit.  exact_ends: a grid (12 digits, as the one-parameter
    sweep always wrote them); else 6 significant digits (a sample)."""
    fmt = "{:.12g}" if exact_ends else "{:.6g}"
    rel = _units.is_flutter_relative
    if rel(lo) != rel(hi):
        raise ScenarioError(file, key, "from and to must both be relative to V_F or both not")
    if rel(lo):
        k0, k1 = (_units.to_si(x, None, V_F=1.0) for x in (lo, hi))
        _order(file, key, k0, k1, lo, hi)
        ks = np.linspace(k0, k1, len(fractions)) if exact_ends else k0 + np.asarray(fractions) * (k1 - k0)
        return [fmt.format(k) + " V_F" for k in ks]
    if isinstance(lo, str) or isinstance(hi, str):
        try:
            q0, q1 = _units.UREG.Quantity(lo), _units.UREG.Quantity(hi)
            q1 = q1.to(q0.units)
        except Exception as e:
            raise ScenarioError(file, key, f"cannot read from/to: {e}") from None
        _order(file, key, q0.magnitude, q1.magnitude, lo, hi)
        xs = (
            np.linspace(q0.magnitude, q1.magnitude, len(fractions))
            if exact_ends
            else q0.magnitude + np.asarray(fractions) * (q1.magnitude - q0.magnitude)
        )
        return [(f"{float(x)!r}" if exact_ends else fmt.format(x)) + f" {q0.units:~}" for x in xs]
    lo, hi = float(lo), float(hi)
    _order(file, key, lo, hi, lo, hi)
    if exact_ends:
        return [float(x) for x in np.linspace(lo, hi, len(fractions))]
    return [float(fmt.format(lo + f * (hi - lo))) for f in fractions]


def _order(file, key, a, b, lo, hi):
    if b < a:
        raise ScenarioError(
            file,
            key + ".to" if key != "sweep" else "sweep.to",
            f"{hi!r} is below from = {lo!r} (a range goes from low to high)",
        )
