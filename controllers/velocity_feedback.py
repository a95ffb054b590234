"""VelocityFeedback FMU: combined plunge/pitch velocity feedback on the flap hinge moment.

u = -(g_h h_dot + g_alpha alpha_dot)   (N.m/m; wingflap.physics.control.velocity_feedback)
Interface: fmu_src/VelocityFeedback/model.toml (the native FMU's). Inputs are the
plant outputs of the same names; u feeds through directly. The gains are tunable:
a change is seen by their setter (fmu_common), and checked once then, not per step.
"""

from fmu_common import WingflapSlave

from wingflap.physics import control

INPUTS = ("h_dot", "alpha_dot")


class VelocityFeedback(WingflapSlave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.declare("VelocityFeedback")
        self.gains = (5.0, 5.0)

    def prepare(self):
        self.require_finite("g_h", "g_alpha")
        self.gains = (self.values["g_h"], self.values["g_alpha"])

    def outputs(self) -> tuple:
        v = self.values
        u = control.velocity_feedback(v["h_dot"], v["alpha_dot"], *self.gains)
        return (self.finite_result(u, INPUTS),)
