"""Shared fixtures: every FMU is built once per test session, from the sources."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

# `wingflap check` finds fmuCheck and fmusim only where it is told (PATH, an
# option or these variables; issue 17): the tests tell it where the checkout's
# independent tools are, when they are there
_TOOLS = Path(__file__).resolve().parents[2] / "shared" / "fmi-tools"
for _var, _name in (("WINGFLAP_FMUCHECK", "fmuCheck"), ("WINGFLAP_FMUSIM", "fmusim")):
    if (_TOOLS / _name).is_file():
        os.environ.setdefault(_var, str(_TOOLS / _name))


@pytest.fixture(scope="session")
def dist(tmp_path_factory) -> Path:
    """A dist/ folder holding freshly built FMUs (build_fmu.py's output but FMI 3.0:
    the native FMUs at the top, the pythonfmu flavour in pythonfmu/).

    Set WINGFLAP_TEST_DIST to reuse a folder between runs while developing.
    """
    from wingflap.fmus.build import build_all

    reuse = os.environ.get("WINGFLAP_TEST_DIST")
    folder = Path(reuse) if reuse else tmp_path_factory.mktemp("dist")
    build_all(folder, flavours=("native", "pythonfmu"))  # FMI 3.0: tests/test_fmi3.py builds its own
    return folder


@pytest.fixture(scope="session")
def native_fmu(tmp_path_factory):
    """native_fmu("LQR") -> path of a freshly built native FMU of that model
    alone (built once per session and model)."""
    from wingflap.fmus import native as build_native

    built: dict = {}
    reuse = os.environ.get("WINGFLAP_TEST_DIST")

    def get(model: str) -> Path:
        if model not in built:
            folder = Path(reuse) if reuse else tmp_path_factory.mktemp(f"native_{model}")
            built[model] = build_native.ensure_built(folder, models=[model])[model]
        return built[model]

    return get


@pytest.fixture(scope="session")
def plant_fmu(native_fmu) -> Path:
    """Path of a freshly built WingFlap.fmu (the plant alone, no controllers)."""
    return native_fmu("WingFlap")


@pytest.fixture(scope="session")
def native_dist(tmp_path_factory):
    """native_dist(["WingFlap", "VelocityFeedback"]) -> a dist/ folder holding the
    native FMUs of exactly those models (built once per session and set)."""
    from wingflap.fmus import native as build_native

    built: dict = {}

    def get(models) -> Path:
        key = tuple(sorted(models))
        if key not in built:
            folder = tmp_path_factory.mktemp("native_dist")
            build_native.ensure_built(folder, models=list(key))
            built[key] = folder
        return built[key]

    return get


@pytest.fixture(scope="session")
def pythonfmu_dist(tmp_path_factory) -> Path:
    """The folder of a fresh build of the pythonfmu flavour alone (what
    ``build_fmu.py`` puts in dist/pythonfmu/). The native controllers are tested in
    their own files; building them here would tie these tests to every native model.
    WINGFLAP_TEST_DIST reuses a dist/ folder between runs, as conftest's ``dist``."""
    from wingflap.fmus.build import build_all
    from wingflap.paths import flavour_dir

    reuse = os.environ.get("WINGFLAP_TEST_DIST")
    folder = Path(reuse) if reuse else tmp_path_factory.mktemp("dist_pythonfmu")
    build_all(folder, flavours=["pythonfmu"])
    return flavour_dir("pythonfmu", folder)
