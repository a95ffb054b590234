"""FLC FMU: Mamdani fuzzy logic control of the flap hinge moment.

e1 = clip(sc1 h_dot), e2 = clip(sc2 alpha_dot) in [-1, 1]; five triangular sets
NB NS ZE PS PB; rule table output = sat(i + j); min-max inference, centroid;
u = -sc3 z (wingflap.physics.control.flc_inference), |u| <= sc3. Interface:
fmu_src/FLC/model.toml. The controller object (checked scalings) is built once
per change of a scaling (fmu_common).
"""

from fmu_common import WingflapSlave

from wingflap.physics import control


class FLC(WingflapSlave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.declare("FLC")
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
