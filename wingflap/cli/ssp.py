"""`wingflap export-ssp SCENARIO -o system.ssp`: one run of a scenario as an SSP 1.0 archive.

    wingflap export-ssp scenarios/<file>.toml [--variant LABEL|INDEX] [--list]
                        [--set KEY=VALUE ...] [--stop T] [--dist DIR] [--drop-delays] [-o FILE]

Exit status: 0 written, 2 a usage or scenario error (a missing --variant among them:
nothing written), 1 what SSP cannot express (a delay without --drop-delays). What the
archive does not carry is printed as ``note: ...`` lines (wingflap.ssp.export).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from wingflap.cli.run import UsageError, parse_set
from wingflap.cosim import scenario as _scenario
from wingflap.ssp import export as _ssp

PROG = "wingflap export-ssp"


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog=PROG,
        description="Export one run of a scenario as an SSP 1.0 archive (SystemStructure.ssd + "
        "resources/*.fmu), runnable by SSP tools such as libcosim and ecos "
        f"(ecos: --parameterSet {_ssp.PARAMETER_SET}).",
    )
    ap.add_argument("scenario", type=Path)
    ap.add_argument("-o", "--output", type=Path, default=None, help="archive to write (default: <scenario name>.ssp)")
    ap.add_argument(
        "--variant", default=None, help="label (or index) of the run to export when the scenario has cases/a sweep"
    )
    ap.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a parameter, as for wingflap run")
    ap.add_argument("--stop", type=float, default=None, help="stop time (s), overrides the file")
    ap.add_argument("--dist", type=Path, default=None, help="folder of built FMUs (default: dist/)")
    ap.add_argument("--list", action="store_true", help="list the scenario's runs and exit")
    ap.add_argument(
        "--drop-delays",
        action="store_true",
        help="export a scenario with delayed connections without the delays (SSP has none)",
    )
    return ap


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    try:
        sc = _scenario.load(args.scenario, dist=args.dist, overrides=parse_set(args.set, prog=PROG), stop=args.stop)
        if args.list:
            for i, r in enumerate(sc.variants()):
                print(f"[{i}] {r.label or '(single run)'}")
            return 0
        system, notes = _ssp.system_from_scenario(sc, args.variant, drop_delays=args.drop_delays)
        out = args.output or Path(f"{system.name}.ssp")
        _ssp.write_ssp(system, out)
    except (_scenario.ScenarioError, UsageError, _ssp.VariantChoiceError) as e:  # nothing could be done
        print(f"{PROG}: {e}", file=sys.stderr)
        return 2
    except _ssp.SspError as e:  # what SSP cannot express
        print(f"{PROG}: {e}", file=sys.stderr)
        return 1
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    print(
        f"{out}: {len(system.components)} FMU(s), {len(system.connections)} connection(s), "
        f"step {system.step:g} s, stop {system.stop:g} s, parameter set {_ssp.PARAMETER_SET!r}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
