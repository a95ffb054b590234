"""Talking to FMUs that exist: loading, describing, stepping them.

Owns the adapter between fmpy and the master (``adapter``: one FMU instance with
named, unit-aware variables, FMI 2.0 and 3.0), what a modelDescription.xml says
(``info``), the cross-check of an FMU against the numpy references
(``crosscheck``) and the plain C hosts and the compiled co-simulation loop
(``host/``). May import the base modules, ``wingflap.results`` and
``wingflap.physics``; never fmus (building), cosim or anything above, so that any
host or tool can use it on an FMU it did not build. See docs/architecture.md.
"""
