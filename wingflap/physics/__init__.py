"""The physics in readable numpy: the references every FMU is held to.

Owns the section model (``model``: Table 1's parameters, the matrices of the paper's
Eqs. 1-18, the time-domain state space), the loads (``loads``: blast, N-wave, step,
gusts), the flap servo (``actuator``), the control laws and their design (``control``:
velocity feedback, LQR, MBB, the fuzzy laws) and the flutter analysis (``flutter``:
eigenvalues with mode tracking and p-k with the exact C(k); ``flutter_plot``: the V-g
and root-locus figure). SI units throughout unless a name says otherwise. May import
the base modules (``wingflap.paths``, ``units``, ``declarations``) and
``wingflap.results`` (to write its plot atomically); nothing from fmi, fmus, cosim or
above: a physics module runs without any FMU built. See docs/architecture.md.
"""
