"""`wingflap check FMU...`: the command line of wingflap.check (what each
check does: wingflap.check.checks; docs/compliance.md)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from wingflap.check import checks, limits, outcome
from wingflap.check.applies import CHECKS

EPILOG = """\
By default every check the package brings runs (validate, symbols, host,
negative, stepsize, starttime, memcheck where valgrind is, cosim, vdmcheck where
Java is); fmuCheck and fmusim run when found (--fmucheck/--fmusim PATH,
$WINGFLAP_FMUCHECK/$WINGFLAP_FMUSIM, PATH), else they are "not installed",
which fails only with --require NAME or --strict.

Exit status: 0 every check passed, was n/a, or its optional tool is not
installed; 1 some check failed, was skipped without --skip, or a --require'd
tool is missing; 2 bad usage.
"""


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="wingflap check",
        description=checks.__doc__,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("fmus", nargs="*", type=Path, metavar="FMU")
    ap.add_argument("--json", action="store_true", help="print one JSON document instead of text")
    ap.add_argument(
        "--junit",
        type=Path,
        metavar="FILE",
        default=None,
        help="also write JUnit XML to FILE: a testsuite per FMU, a testcase per check",
    )
    ap.add_argument(
        "--skip",
        action="append",
        default=[],
        metavar="NAME",
        choices=CHECKS,
        help="do not run check NAME (repeatable): " + ", ".join(CHECKS),
    )
    ap.add_argument(
        "--require",
        action="append",
        default=[],
        metavar="NAME",
        choices=CHECKS,
        help="check NAME must run: its tool not installed fails the run (repeatable)",
    )
    ap.add_argument("--strict", action="store_true", help="every check that applies must run")
    ap.add_argument(
        "--timeout",
        type=float,
        default=limits.DEFAULT_TIMEOUT_S,
        metavar="S",
        help=f"time limit of each program run, s (default {limits.DEFAULT_TIMEOUT_S:g}); "
        "a hanging FMU costs one limit per interface",
    )
    ap.add_argument("--jobs", "-j", type=int, default=1, metavar="N", help="check N FMUs at once (default 1)")
    ap.add_argument(
        "--cross-check",
        type=Path,
        metavar="DIR",
        default=None,
        help="also compare each FMU's cross-check folder under DIR (from build_fmu.py "
        "--cross-check DIR) with a fresh run; with no FMU given, check every FMU "
        "found under DIR",
    )
    ap.add_argument(
        "--vdmcheck-jar",
        default=None,
        metavar="JAR",
        help="VDMCheck2 jar (default: $VDMCHECK_JAR, the cache, or fetched with mvn)",
    )
    ap.add_argument(
        "--fmucheck",
        default=None,
        metavar="PATH",
        help="the FMU Compliance Checker (default: $WINGFLAP_FMUCHECK, else fmuCheck on PATH)",
    )
    ap.add_argument(
        "--fmusim", default=None, metavar="PATH", help="fmusim (default: $WINGFLAP_FMUSIM, else fmusim on PATH)"
    )
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    fmus = list(args.fmus)
    if not fmus and args.cross_check:
        fmus = sorted(Path(args.cross_check).rglob("*.fmu"))
    if not fmus:
        ap.print_usage(sys.stderr)
        print("wingflap check: no FMU given", file=sys.stderr)
        return 2
    if not args.timeout > 0:
        print(f"wingflap check: --timeout {args.timeout:g}: must be a positive number of seconds", file=sys.stderr)
        return 2
    if args.jobs < 1:
        print(f"wingflap check: --jobs {args.jobs}: must be 1 or more", file=sys.stderr)
        return 2
    policy = outcome.Policy(tuple(args.skip), tuple(args.require), args.strict)
    t0 = time.perf_counter()
    reports = checks.check_all(
        fmus,
        jobs=args.jobs,
        skip=policy.skip,
        cross_check=args.cross_check,
        vdmcheck_jar=args.vdmcheck_jar,
        fmucheck=args.fmucheck,
        fmusim=args.fmusim,
        timeout=args.timeout,
    )
    wall = time.perf_counter() - t0
    ok = all(r.ok(policy=policy) for r in reports)
    if args.junit:
        try:
            Path(args.junit).write_bytes(outcome.junit_xml(reports, policy))
        except OSError as e:
            print(f"wingflap check: --junit {args.junit}: {e.strerror or e}", file=sys.stderr)
            return 2
    if outcome.in_github_actions():
        for line in outcome.github_annotations(reports, policy):
            print(line)
    if args.json:
        print(outcome.json_document(reports, policy))
    else:
        for r in reports:
            print(outcome.format_report(r, policy=policy))
        n_ok = sum(r.ok(policy=policy) for r in reports)
        print(
            f"{n_ok} of {len(reports)} FMU(s) passed in {wall:.1f} s"
            + (f" ({args.jobs} at a time)" if args.jobs > 1 else "")
        )
    sys.stdout.flush()
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
