"""`wingflap run SCENARIO`: run every case and sweep point of a scenario file.

    wingflap run scenarios/<file>.toml [--set V="1.02 V_F"] [--stop T] [--out DIR]
                 [--workers N] [--scheduler tcp://host:port] [--dist DIR] [--no-plot]
                 [--loop auto|native|python]

Exit status (the same for every wingflap command):
    0    done
    1    a run failed (an FMU call failed, a value became non-finite)
    2    usage error: bad options, or a scenario that cannot run (nothing ran)
    130  interrupted by Ctrl-C, 143 by SIGTERM (finished runs kept in <out>.incomplete/)
Every error is one line on stderr, no traceback (a failed FMU call adds the FMU's
last log lines below it).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
import tomllib
from pathlib import Path

EXIT_FAILED, EXIT_USAGE = 1, 2


class UsageError(Exception):
    """A command line that cannot be carried out; the message says why."""


def parse_set(items, prog: str = "wingflap run") -> dict:
    """--set KEY=VALUE items -> {key: value} (a TOML value, else the text: 1.02 V_F, 457 ft/s)."""
    out = {}
    for item in items or []:
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise UsageError(f"{prog}: --set expects KEY=VALUE, got {item!r}")
        value = value.strip()
        try:
            out[key.strip()] = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            out[key.strip()] = value  # a bare string such as 1.02 V_F or 457 ft/s
    return out


def _on_sigterm(signum, frame):
    from wingflap.cosim.sweep import Terminated

    raise Terminated()


def main(argv=None) -> int:
    from wingflap.cosim import outputs, scenario, sweep
    from wingflap.cosim.master import RunError
    from wingflap.results.files import ResultsError

    ap = argparse.ArgumentParser(
        prog="wingflap run",
        description="Run a scenario file (every case and sweep point).",
        epilog="exit status: 0 done, 1 a run failed, 2 usage or scenario error, 130/143 interrupted",
    )
    ap.add_argument("scenario", type=Path)
    ap.add_argument("--out", type=Path, default=None, help="output folder (default: results/<name>/)")
    ap.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:port) for the runs")
    ap.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help='override a parameter (wins over cases): V="1.02 V_F", plant.zeta_beta=0.005, master.step=0.002',
    )
    ap.add_argument("--stop", type=float, default=None, help="stop time (s), overrides the file")
    ap.add_argument("--no-plot", action="store_true", help="write no PNG files")
    ap.add_argument(
        "--resume",
        action="store_true",
        help="continue an interrupted sweep's Parquet store (<out>.incomplete/): runs already stored are not run again",
    )
    ap.add_argument("--workers", type=int, default=None, help="processes (default: all cores; 1 = serial)")
    ap.add_argument("--dist", type=Path, default=None, help="folder of built FMUs (default: dist/)")
    ap.add_argument(
        "--loop",
        choices=("auto", "native", "python"),
        default=None,
        help="the step loop: compiled (native), Python, or auto (compiled when a C compiler "
        "is there; default: $WINGFLAP_LOOP, else auto)",
    )
    args = ap.parse_args(argv)
    if args.loop:
        os.environ["WINGFLAP_LOOP"] = args.loop  # worker processes inherit it
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        sc = scenario.load(args.scenario, dist=args.dist, overrides=parse_set(args.set), stop=args.stop)
        out = args.out or Path("results") / sc.name
        t0 = time.perf_counter()
        summary = sweep.run_all(
            sc, out, workers=args.workers, scheduler=args.scheduler, plot=not args.no_plot, resume=args.resume
        )
    except (UsageError, scenario.ScenarioError, ResultsError) as e:
        print(f"wingflap run: {e}", file=sys.stderr)
        return EXIT_USAGE
    except RunError as e:
        print(f"wingflap run: {e}", file=sys.stderr)
        return EXIT_FAILED
    except sweep.Interrupted as e:
        print(f"wingflap run: {e}; {out} is unchanged", file=sys.stderr)
        return 128 + int(e.signal)
    except KeyboardInterrupt:  # before any run started
        print("wingflap run: interrupted before any run finished; nothing was written", file=sys.stderr)
        return 128 + int(signal.SIGINT)
    except sweep.Terminated:
        print("wingflap run: terminated before any run finished; nothing was written", file=sys.stderr)
        return 128 + int(signal.SIGTERM)
    finally:
        signal.signal(signal.SIGTERM, previous)
    print(f"{sc.name}: {summary.n_runs} run(s) in {time.perf_counter() - t0:.1f} s -> {out}")
    for line in outputs.terminal_lines(sc, summary.results, summary.n_runs):
        print(line)
    return 0
