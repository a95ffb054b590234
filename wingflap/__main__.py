"""python -m wingflap: the same as the ``wingflap`` command."""

import sys

from wingflap.cli.main import main

sys.exit(main())
