"""python -m wingflap.report (the same as ``wingflap report``)."""
import sys

from wingflap.cli.report import main

sys.exit(main())
