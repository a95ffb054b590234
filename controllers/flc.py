"""FLC FMU: Mamdani fuzzy logic control of the flap hinge moment.

e1 = clip(sc1 h_dot), e2 = clip(sc2 alpha_dot) in [-1, 1]; five triangular sets
NB NS ZE PS PB; rule table output = sat(i + j); min-max inference, centroid;
u = -sc3 z (wingflap.control.flc_inference), |u| <= sc3. The controller object
(checked scalings) is built once per change of a scaling (fmu_common).
"""
from fmu_common import WingflapSlave

from wingflap import control


class FLC(WingflapSlave):
    description = ("Fuzzy logic controller (Mamdani min-max, centroid) on plunge velocity and "
                   "pitch rate, output hinge moment scaled by sc3")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.parameter("sc1", 0.2, "input scaling of h_dot into [-1, 1] (s/m)", tunable=True)
        self.parameter("sc2", 0.2, "input scaling of alpha_dot into [-1, 1] (s/rad)", tunable=True)
        self.parameter("sc3", 20.0, "output scaling: the largest hinge moment (N.m/m), >= 0", tunable=True)
        self.input("h_dot", "plunge velocity from the plant (m/s, positive down)")
        self.input("alpha_dot", "pitch rate from the plant (rad/s, nose up)")
        self.output("u", "flap hinge moment command (N.m/m, trailing edge down)")
        self.controller = None

    def prepare(self):
        v = self.values
        try:
            self.controller = control.FuzzyController(v["sc1"], v["sc2"], v["sc3"])
        except ValueError as e:
            self.fail(str(e))

    def outputs(self) -> tuple:
        # the inputs are clipped inside, so a non-finite one must be refused first
        self.require_finite("h_dot", "alpha_dot")
        return (float(self.controller(self.values["h_dot"], self.values["alpha_dot"])),)
