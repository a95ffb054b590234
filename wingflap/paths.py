"""Where things are: the repository (for sources) and dist/ (built FMUs)."""
import os
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FMU_SRC = REPO / "fmu_src"
CONTROLLERS_SRC = REPO / "controllers"
SCENARIOS = REPO / "scenarios"


def dist_dir() -> Path:
    """Output folder of build_fmu.py: $WINGFLAP_DIST or <repo>/dist."""
    return Path(os.environ.get("WINGFLAP_DIST", REPO / "dist"))
