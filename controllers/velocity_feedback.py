"""VelocityFeedback FMU: combined plunge/pitch velocity feedback on the flap hinge moment.

u = -(g_h h_dot + g_alpha alpha_dot)   (N.m/m; wingflap.control.velocity_feedback)
Inputs are the plant outputs of the same names; u feeds through directly. The
gains are tunable: a change is seen by their setter (fmu_common), and checked
once then, not per step.
"""
from fmu_common import WingflapSlave

from wingflap import control

INPUTS = ("h_dot", "alpha_dot")


class VelocityFeedback(WingflapSlave):
    description = ("Plunge/pitch velocity feedback u = -(g_h h_dot + g_alpha alpha_dot) "
                   "on the flap hinge moment (paper Eq. 22 with the plunge velocity)")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.parameter("g_h", 5.0, "plunge velocity gain (N.s/m: N.m/m of hinge moment per m/s)",
                       tunable=True)
        self.parameter("g_alpha", 5.0, "pitch rate gain (N.m.s/(m.rad): N.m/m per rad/s)",
                       tunable=True)
        self.input("h_dot", "plunge velocity from the plant (m/s, positive down)")
        self.input("alpha_dot", "pitch rate from the plant (rad/s, nose up)")
        self.output("u", "flap hinge moment command (N.m/m, trailing edge down)")
        self.gains = (5.0, 5.0)

    def prepare(self):
        self.require_finite("g_h", "g_alpha")
        self.gains = (self.values["g_h"], self.values["g_alpha"])

    def outputs(self) -> tuple:
        v = self.values
        u = control.velocity_feedback(v["h_dot"], v["alpha_dot"], *self.gains)
        return (self.finite_result(u, INPUTS),)
