"""LQR FMU: infinite-horizon full-state regulator on the paper's 10-state vector.

Interface: fmu_src/LQR/model.toml (the native FMU's): every plant parameter
first (same names, units, defaults and variability as WingFlap.fmu), the weights,
u_max, the inputs x[1..10], the output u and the gain K[1..10] as calculated
parameters. At fmi2ExitInitializationMode it solves the CARE for the plant
parameters it is given on the 8 aeroelastic states and applies u = -K x
(wingflap.physics.control.lqr_design), clipped to +-u_max when u_max > 0 and finite. The
design is redone only after a parameter changed (fmu_common); per step u is a
math.fsum of ten products (wingflap.physics.control.clipped_command, the same function as
control.lqr_command).
"""

import math
import operator

from fmu_common import WingflapSlave

from wingflap import declarations as decl
from wingflap.physics import control, model

PAPER_INPUTS = [f"x[{k}]" for k in range(1, 11)]
GAINS = [f"K[{k}]" for k in range(1, 11)]  # calculated parameters, K[k] on x[k]
read_paper_state = operator.itemgetter(*PAPER_INPUTS)  # values -> (x[1], ..., x[10])
WEIGHTS = ("q_disp", "q_vel", "q_lag", "r_u")


def plant_parameters(slave) -> dict:
    return {v.name: slave.values[v.name] for v in decl.by_causality("parameter")}


def weights(slave) -> dict:
    return {k: slave.values[k] for k in WEIGHTS}


def publish_gain(slave, K10):
    """The gain as the calculated parameters K[1..10] (Python floats)."""
    slave.calculated.update(zip(GAINS, K10))


class LQR(WingflapSlave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.declare("LQR")
        self.K10 = ()  # gain on x[1..10] (Python floats), set by prepare()
        self.lim = math.inf  # clip level (N.m/m)

    def prepare(self):
        """The CARE design (~1 ms) for the current parameters: once per change."""
        try:
            self.lim = control.limit(self.values["u_max"])
        except ValueError as e:
            self.fail(str(e))
        try:
            design = control.lqr_design(plant_parameters(self), **weights(self))
        except (ValueError, model.ParameterError) as e:
            self.fail(f"LQR design failed: {e} (parameters set: {self.changed_parameters()})")
        self.K10 = control.gain_tuple(design.K10)
        publish_gain(self, self.K10)

    def outputs(self) -> tuple:
        x10 = read_paper_state(self.values)
        return (self.finite_result(control.clipped_command(self.K10, x10, self.lim), PAPER_INPUTS),)
