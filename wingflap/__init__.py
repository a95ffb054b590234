"""wingflap: FMI co-simulation of active flutter suppression on a 2-D wing-flap section.

Kept import-light on purpose: the pythonfmu controller FMUs bundle parts of this
package and must not pull in the master's dependencies. The Python API is
reached lazily from here:

    import wingflap
    sc = wingflap.scenario_from_dict({...})     # or wingflap.load_scenario("file.toml")
    res = wingflap.run(sc)                      # one run: res["plant.alpha"], res.to_dataframe()
    summary = wingflap.run_all(sc, "results/x") # every case and sweep point, files written
"""

_API = {
    "scenario_from_dict": ("wingflap.cosim.scenario", "from_dict"),
    "load_scenario": ("wingflap.cosim.scenario", "load"),
    "run": ("wingflap.cosim.master", "run"),
    "run_all": ("wingflap.cosim.sweep", "run_all"),
    "load_results": ("wingflap.results.store", "load"),
}


def __getattr__(name):
    if name == "__version__":  # from the installed metadata: pyproject.toml is its one source
        from importlib.metadata import PackageNotFoundError, version

        try:
            return version("wingflap")
        except PackageNotFoundError:  # a bare source tree, never installed
            return "0+unknown"
    if name in _API:
        import importlib

        module, attr = _API[name]
        return getattr(importlib.import_module(module), attr)
    raise AttributeError(f"module 'wingflap' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_API) + ["__version__"])
