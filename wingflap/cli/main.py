"""The `wingflap` command: one subcommand per module, each with its own `main(argv)`."""
from __future__ import annotations

import importlib
import sys

COMMANDS = {
    "flutter": ("wingflap.physics.flutter", "flutter speeds of every mode (eigenvalue and p-k)"),
    "build": ("wingflap.fmus.build", "build every FMU into dist/"),
    "run": ("wingflap.cli.run", "run a scenario file"),
    "export-ssp": ("wingflap.ssp.export", "export a scenario as an SSP 1.0 archive"),
    "check": ("wingflap.check.checks", "FMU compliance checks"),
    "report": ("wingflap.report", "reproduce the paper's figures in one page"),
}


def usage() -> str:
    lines = ["usage: wingflap COMMAND [options]", "", "commands:"]
    lines += [f"  {name:<11} {help_}" for name, (_, help_) in COMMANDS.items()]
    lines += ["", "wingflap COMMAND --help for a command's options"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help"):
        print(usage())
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"wingflap: unknown command {name!r}\n\n{usage()}", file=sys.stderr)
        return 2
    module = importlib.import_module(COMMANDS[name][0])
    return int(module.main(rest) or 0)


if __name__ == "__main__":
    sys.exit(main())
