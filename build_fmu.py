#!/usr/bin/env python3
"""Build every wingflap FMU into dist/ (see `python build_fmu.py --help`; the same as `wingflap build`)."""

import sys

from wingflap.cli.build import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:], prog="python build_fmu.py"))
