"""What `wingflap check` found, and the forms it is reported in: text, one JSON
document, JUnit XML (a testsuite per FMU, a testcase per check) and GitHub
Actions annotations.  Times in s.
"""

from __future__ import annotations

import json
import os
import socket
import time
from dataclasses import asdict, dataclass, field
from xml.etree import ElementTree as ET

# "pass"; "fail"; "skipped": applies but did not run (a failure unless asked
# for with --skip, or a check of an interface that already hit its time
# limit); "n/a": does not apply to this FMU (never a failure); "not installed":
# an optional tool is absent (a failure only with --require NAME or --strict).
STATUSES = ("pass", "fail", "skipped", "n/a", "not installed")


@dataclass
class Result:
    check: str
    status: str  # one of STATUSES
    detail: str = ""
    seconds: float = 0.0  # wall time of the check


@dataclass
class Policy:
    """Which results fail a run besides "fail": skip: checks left out on
    purpose; require: checks whose tool must be there; strict: every check."""

    skip: tuple = ()
    require: tuple = ()
    strict: bool = False

    def fails(self, r: Result) -> bool:
        if r.status == "fail":
            return True
        if r.status == "skipped":
            return r.check not in self.skip
        if r.status == "not installed":
            return self.strict or r.check in self.require
        return False


@dataclass
class Report:
    fmu: str
    model: str = ""
    results: list = field(default_factory=list)
    fmi_version: str = ""  # modelDescription.xml's fmiVersion
    interfaces: list = field(default_factory=list)  # "cs", "me", "se"
    seconds: float = 0.0  # wall time of every check of this FMU

    def ok(self, skip=(), policy: Policy | None = None) -> bool:
        policy = policy or Policy(tuple(skip))
        return not any(policy.fails(r) for r in self.results)


def interfaces_label(report: Report) -> str:
    if not report.fmi_version:
        return "?"
    return f"FMI {report.fmi_version} " + ("+".join(n.upper() for n in report.interfaces) or "no interface")


def format_report(report: Report, skip=(), policy: Policy | None = None) -> str:
    head = (
        f"{'PASS' if report.ok(skip, policy) else 'FAIL'}  {report.model or '?'}  "
        f"({interfaces_label(report)})  {report.fmu}  [{report.seconds:.1f} s]"
    )
    lines = [head]
    for r in report.results:
        detail = r.detail.strip().splitlines() or [""]
        lines.append(f"  {r.status:<13} {r.check:<19} {r.seconds:6.1f} s  {detail[0]}")
        lines += [f"  {'':<13} {'':<19} {'':<8}  {d}" for d in detail[1:]]
    return "\n".join(lines)


def json_document(reports: list, policy: Policy) -> str:
    doc = {
        "ok": all(r.ok(policy=policy) for r in reports),
        "skip": list(policy.skip),
        "require": list(policy.require),
        "strict": policy.strict,
        "fmus": [
            dict(
                fmu=r.fmu,
                model=r.model,
                fmi_version=r.fmi_version,
                interfaces=r.interfaces,
                ok=r.ok(policy=policy),
                seconds=r.seconds,
                checks=[asdict(x) for x in r.results],
            )
            for r in reports
        ],
    }
    return json.dumps(doc, indent=2)


def _xml_text(text: str) -> str:
    """XML 1.0 has no place for most control characters (an FMU's log may hold them)."""
    return "".join(c if c in "\t\n\r" or ord(c) >= 0x20 else f"\\x{ord(c):02x}" for c in text)


def junit_xml(reports: list, policy: Policy) -> bytes:
    """JUnit XML as Jenkins, GitLab and the GitHub test-report actions read it:
    <testsuites> of one <testsuite> per FMU, one <testcase> per check; a failed
    check (or an unasked skip, or a required tool absent) holds <failure
    message=...>detail</failure>; n/a, --skip and optional tools that are not
    installed are <skipped message=.../>."""
    root = ET.Element("testsuites", name="wingflap check")
    total = dict(tests=0, failures=0, skipped=0, time=0.0)
    stamp = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime())
    for i, rep in enumerate(reports):
        failures = sum(policy.fails(r) for r in rep.results)
        skipped = sum(not policy.fails(r) and r.status != "pass" for r in rep.results)
        suite = ET.SubElement(
            root,
            "testsuite",
            name=f"{rep.model or '?'} ({rep.fmu})",
            tests=str(len(rep.results)),
            failures=str(failures),
            errors="0",
            skipped=str(skipped),
            time=f"{rep.seconds:.3f}",
            timestamp=stamp,
            hostname=socket.gethostname() or "localhost",
            id=str(i),
            package="wingflap.check",
        )
        props = ET.SubElement(suite, "properties")
        for name, value in (
            ("fmu", rep.fmu),
            ("fmiVersion", rep.fmi_version),
            ("interfaces", ",".join(rep.interfaces)),
        ):
            ET.SubElement(props, "property", name=name, value=_xml_text(value))
        for r in rep.results:
            case = ET.SubElement(
                suite,
                "testcase",
                name=r.check,
                classname=f"wingflap.check.{rep.model or 'unknown'}",
                time=f"{r.seconds:.3f}",
            )
            first = _xml_text((r.detail.strip().splitlines() or [r.status])[0])
            if policy.fails(r):
                node = ET.SubElement(case, "failure", message=first, type=r.status)
                node.text = _xml_text(r.detail)
            elif r.status != "pass":
                ET.SubElement(case, "skipped", message=_xml_text(f"{r.status}: {first}"))
            else:
                ET.SubElement(case, "system-out").text = _xml_text(r.detail)
        total["tests"] += len(rep.results)
        total["failures"] += failures
        total["skipped"] += skipped
        total["time"] += rep.seconds
    root.set("tests", str(total["tests"]))
    root.set("failures", str(total["failures"]))
    root.set("errors", "0")
    root.set("skipped", str(total["skipped"]))
    root.set("time", f"{total['time']:.3f}")
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)


def _escape_data(s: str) -> str:
    # GitHub's workflow-command escaping (actions/toolkit, command.ts)
    return s.replace("%", "%25").replace("\r", "%0D").replace("\n", "%0A")


def _escape_property(s: str) -> str:
    return _escape_data(s).replace(":", "%3A").replace(",", "%2C")


def github_annotations(reports: list, policy: Policy) -> list:
    """`::error file=FMU,title=...::detail` for every result that fails the run,
    `::warning` for a required-nowhere tool that is not installed."""
    lines = []
    for rep in reports:
        for r in rep.results:
            if policy.fails(r):
                kind = "error"
            elif r.status == "not installed":
                kind = "warning"
            else:
                continue
            title = _escape_property(f"wingflap check {r.check}: {r.status}")
            lines.append(f"::{kind} file={_escape_property(rep.fmu)},title={title}::{_escape_data(r.detail.strip())}")
    return lines


def in_github_actions() -> bool:
    return os.environ.get("GITHUB_ACTIONS") == "true"
