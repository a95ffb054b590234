"""What a run leaves behind, and nothing about how it was made.

Owns the result files (``files``: atomic writes, the staging folder and its one
rename, CSV/JSON with units in their headers), one run's results as named numpy
arrays (``run``) and the plots of time histories (``plots``). May import only the base
modules (``wingflap.paths``, ``units``, ``declarations``): every other layer writes its
results through it, so it must not depend on any of them. See docs/architecture.md.
"""
