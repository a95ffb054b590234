"""A scenario as an SSP 1.0 archive, run by libcosim and by ecos.

Owns the translation of a resolved scenario into SystemStructure.ssd (``ssd``), its one
parameter set that every SSP tool applies the same (``parameters``), the runners
(``libcosim``, ``ecos``) and the scenario -> system step (``export``, which also
re-exports every public name). May import the base modules, results, physics, fmi, fmus
and cosim (a scenario is read by cosim's own code); never check, report (its peers) or
cli. Its command line lives in ``wingflap.cli.ssp``. See docs/master.md (SSP export) and
docs/architecture.md.
"""
