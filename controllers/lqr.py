"""LQR FMU: infinite-horizon full-state regulator on the paper's 10-state vector.

At fmi2ExitInitializationMode it solves the CARE for the plant parameters it is
given (every plant parameter, same names, units and defaults as WingFlap.fmu) on
the 8 aeroelastic states and applies u = -K10 x10 (wingflap.control.lqr_design),
clipped to +-u_max when u_max > 0 and finite. The design is redone only after a
parameter changed (fmu_common); per step u is a math.fsum of ten products
(wingflap.control.clipped_command, the same function as control.lqr_command).
"""
import math
import operator

from fmu_common import WingflapSlave

from wingflap import control, model
from wingflap import variables as decl

PAPER_INPUTS = [f"x[{k}]" for k in range(1, 11)]
read_paper_state = operator.itemgetter(*PAPER_INPUTS)   # values -> (x[1], ..., x[10])


def register_plant_parameters(slave):
    """Every plant parameter, as declared for the plant FMU (SI start values)."""
    for v in decl.by_causality("parameter"):
        if v.type == "Integer":
            slave.integer_parameter(v.name, v.start, v.description)
        else:
            # Same variability as on the plant: V is tunable there, so here too; a
            # new V between steps redesigns the gain (gain scheduling).
            slave.parameter(v.name, v.start, f"plant parameter: {v.description}",
                            tunable=v.variability == "tunable")


def register_weights(slave):
    slave.parameter("q_disp", 1.0, "LQR weight on the paper's displacements x[4..6] = (h/b, alpha, beta)")
    slave.parameter("q_vel", 0.0, "LQR weight on the paper's rates x[1..3] = (h_dot/b, alpha_dot, beta_dot) (s^2)")
    slave.parameter("q_lag", 0.0, "LQR weight on the paper's lag states x[7..10]")
    slave.parameter("r_u", 1e-6, "LQR weight on u^2 (1/(N.m/m)^2, relative to the state weights)")


def plant_parameters(slave) -> dict:
    return {v.name: slave.values[v.name] for v in decl.by_causality("parameter")}


def weights(slave) -> dict:
    return {k: slave.values[k] for k in ("q_disp", "q_vel", "q_lag", "r_u")}


class LQR(WingflapSlave):
    description = ("Infinite-horizon LQR u = -K x on the paper's state vector x[1]..x[10]; "
                   "K from the CARE of wingflap.model at the given plant parameters")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        register_plant_parameters(self)
        register_weights(self)
        self.parameter("u_max", 0.0, "hinge moment limit (N.m/m); 0 or inf: unbounded")
        for name in PAPER_INPUTS:
            self.input(name, f"paper state {name} from the plant (Eq. 5)")
        self.output("u", "flap hinge moment command (N.m/m, trailing edge down)")
        self.K10 = ()          # gain on x[1..10] (Python floats), set by prepare()
        self.lim = math.inf    # clip level (N.m/m)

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

    def outputs(self) -> tuple:
        x10 = read_paper_state(self.values)
        return (self.finite_result(control.clipped_command(self.K10, x10, self.lim), PAPER_INPUTS),)
