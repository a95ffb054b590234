"""MBB FMU: modified bang-bang control of the flap hinge moment.

s = R^-1 B' P x (= K10 x10, N.m/m) with P from the CARE (design = 0) or the
Lyapunov equation (design = 1, open loop must be stable), then
mode 0: u = -u_max sat(s/delta) (delta = 0: pure bang-bang -u_max sgn(s));
mode 1: u = -u_max sgn(s) outside the dead zone |s| <= delta, else 0.
|u| <= u_max always (wingflap.control.mbb_command).
"""
from fmu_common import WingflapSlave
from lqr import PAPER_INPUTS, DesignCache, plant_parameters, register_plant_parameters, register_weights

from wingflap import control, model


class MBB(WingflapSlave):
    description = ("Modified bang-bang u = -u_max sat(B'Px/delta) (linear band) or with a dead "
                   "zone, on the paper's state vector; P from the Riccati or Lyapunov equation")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        register_plant_parameters(self)
        register_weights(self)
        self.parameter("u_max", 10.0, "hinge moment bound (N.m/m), > 0")
        self.parameter("delta", 10.0, "linear band half-width or dead zone of s = K10 x10 (N.m/m), >= 0")
        self.integer_parameter("mode", 0, "0: linear band u = -u_max sat(s/delta); 1: dead zone")
        self.integer_parameter("design", 0, "0: P from the Riccati equation; 1: from the Lyapunov equation")
        for name in PAPER_INPUTS:
            self.input(name, f"paper state {name} from the plant (Eq. 5)")
        self.output("u", self.command, "flap hinge moment command (N.m/m, trailing edge down)")
        self.caches = {0: DesignCache(control.lqr_design), 1: DesignCache(control.lyapunov_design)}

    def design(self):
        d = self.values["design"]
        if d not in self.caches:
            self.fail(f"design = {d} must be 0 (Riccati) or 1 (Lyapunov)")
        weights = {k: self.values[k] for k in ("q_disp", "q_vel", "q_lag", "r_u")}
        try:
            return self.caches[d].get(plant_parameters(self), weights)
        except (ValueError, model.ParameterError) as e:
            self.fail(f"MBB design failed: {e}")

    def _check(self):
        v = self.values
        try:
            control.mbb_command(0.0, v["u_max"], v["delta"], v["mode"])
        except ValueError as e:
            self.fail(str(e))
        self.design()

    def exit_initialization_mode(self):
        self.guarded(self._check)()

    def command(self) -> float:
        self.require_finite(*PAPER_INPUTS)
        v = self.values
        s = self.design().switching_signal([v[n] for n in PAPER_INPUTS])
        try:
            return control.mbb_command(s, v["u_max"], v["delta"], v["mode"])
        except ValueError as e:
            self.fail(str(e))
