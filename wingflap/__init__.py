"""wingflap: FMI 2.0 co-simulation of active flutter suppression on a 2-D wing-flap section.

Kept import-light on purpose: the controller FMUs bundle parts of this package
and must not pull in the master's dependencies.
"""
__version__ = "0.1.0"
