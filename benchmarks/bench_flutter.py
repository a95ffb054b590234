"""Timing of the flutter analysis (prints numbers; no asserts).

    python benchmarks/bench_flutter.py

flutter_speed() is what scenarios call to express speeds as fractions of V_F;
target: under 50 ms to 0.01 ft/s (the brentq tolerance is 1e-5 m/s).
"""

from __future__ import annotations

import time

from wingflap.declarations import ft_per_s
from wingflap.physics import flutter as F


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), sorted(times)[len(times) // 2], out


def main() -> None:
    F.flutter_speed()  # warm imports and caches
    rows = [
        ("flutter_speed() eigen, bending-torsion", lambda: F.flutter_speed(), 20),
        ("flutter_speed(mode=None) eigen", lambda: F.flutter_speed(mode=None), 20),
        ("flutter_speed(method='pk')", lambda: F.flutter_speed(method="pk"), 3),
        ("eigen_crossings() full sweep (60 pts + refinement)", lambda: F.eigen_crossings(), 5),
        ("pk_crossings() full sweep (60 pts, exact C(k))", lambda: F.pk_crossings(), 3),
    ]
    print(f"{'what':<52} {'best ms':>9} {'median ms':>10}  result")
    for name, fn, n in rows:
        best, med, out = best_of(fn, n)
        res = f"{ft_per_s(out):.3f} ft/s" if isinstance(out, float) else f"{len(out)} crossings"
        print(f"{name:<52} {best * 1e3:9.2f} {med * 1e3:10.2f}  {res}")


if __name__ == "__main__":
    main()
