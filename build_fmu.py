#!/usr/bin/env python3
"""Build every wingflap FMU into dist/ (see `python build_fmu.py --help`)."""
import sys

from wingflap.fmus.build import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
