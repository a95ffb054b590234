"""The `wingflap` command: one subcommand per module of wingflap.cli, each with its own `main(argv)`.

    wingflap COMMAND [options]      wingflap --version      wingflap --help

Bare ``wingflap`` prints the usage to stderr and exits 2 (a usage error); a command
that needs an extra that is not installed prints one line naming it and exits 2.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys

from wingflap.extras import MissingExtra

# command -> (its module in wingflap.cli, one line of help); a command whose module is not
# there (not yet written, or left out of a trimmed installation) is not offered
COMMANDS = {
    "build": ("wingflap.cli.build", "build every FMU into dist/"),
    "run": ("wingflap.cli.run", "run a scenario file"),
    "flutter": ("wingflap.cli.flutter", "flutter speeds of every mode (eigenvalue and p-k)"),
    "linearize": ("wingflap.cli.linearize", "A, B, C, D of an FMU at its operating point"),
    "check": ("wingflap.cli.check", "FMU compliance checks"),
    "export-ssp": ("wingflap.cli.ssp", "export a scenario as an SSP 1.0 archive"),
    "report": ("wingflap.cli.report", "reproduce the paper's figures in one page"),
}


def version() -> str:
    """The installed distribution's version (pyproject.toml is its one source)."""
    import wingflap

    return wingflap.__version__


def _module(name: str) -> str | None:
    """The module that runs command ``name``, or None when it is not there."""
    module = COMMANDS[name][0]
    return module if importlib.util.find_spec(module) is not None else None


def usage() -> str:
    lines = ["usage: wingflap COMMAND [options]", "       wingflap --version", "", "commands:"]
    lines += [f"  {name:<11} {help_}" for name, (_, help_) in COMMANDS.items() if _module(name)]
    lines += ["", "wingflap COMMAND --help for a command's options"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv:
        print(usage(), file=sys.stderr)
        return 2
    if argv[0] in ("-h", "--help"):
        print(usage())
        return 0
    if argv[0] in ("-V", "--version"):
        print(f"wingflap {version()}")
        return 0
    name, rest = argv[0], argv[1:]
    module = _module(name) if name in COMMANDS else None
    if module is None:
        print(f"wingflap: unknown command {name!r}\n\n{usage()}", file=sys.stderr)
        return 2
    try:
        return int(importlib.import_module(module).main(rest) or 0)
    except MissingExtra as e:
        print(e.for_command(f"wingflap {name}"), file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
