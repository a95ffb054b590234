"""Making FMUs: every flavour from one declaration per model.

A model is one folder ``fmu_src/<Model>/`` (its C and its ``model.toml``), found
by ``sources.available_models``.  Owns the builds: ``sources`` (the models found
and their C files), ``generate`` (the C variable tables), ``fmi2_xml`` (FMI 2.0
modelDescription.xml and buildDescription.xml), ``docs`` (the docs' variables
tables), ``native`` (the FMI 2.0 CS + ME FMUs, a binary per platform of
wingflap.fmi.platforms), ``fmi3`` (the same C as FMI 3.0), ``pythonfmu`` (the
pythonfmu flavour of the laws), ``description`` (the repair of pythonfmu's
modelDescription.xml) and ``build`` (every flavour, what ``wingflap build`` and
build_fmu.py run; their argparse is wingflap.cli.build). May import the base
modules, ``wingflap.results``, ``wingflap.physics`` and ``wingflap.fmi`` (the
platforms; the cross-check of a fresh build loads it); never cosim, ssp, check,
report or cli. See docs/architecture.md and docs/fmu.md.
"""
