"""MBB FMU: modified bang-bang control of the flap hinge moment.

s = R^-1 B' P x (= K x, N.m/m) with P from the CARE (design = 0) or the
Lyapunov equation (design = 1, open loop must be stable), then
mode 0: u = -u_max sat(s/delta) (delta = 0: pure bang-bang -u_max sgn(s));
mode 1: u = -u_max sgn(s) outside the dead zone |s| <= delta, else 0.
|u| <= u_max always (wingflap.physics.control.mbb_command = check_mbb + mbb_law).
Interface: fmu_src/MBB/model.toml (the native FMU's): outputs u and the switching
signal s, the gain K[1..10] as calculated parameters. The design and the parameter
checks run once per parameter change (fmu_common).
"""

from fmu_common import WingflapSlave
from lqr import PAPER_INPUTS, plant_parameters, publish_gain, read_paper_state, weights

from wingflap.physics import control, model

DESIGNERS = {0: control.lqr_design, 1: control.lyapunov_design}


class MBB(WingflapSlave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.declare("MBB")
        self.K10 = ()
        self.law = (10.0, 10.0, 0)  # (u_max, delta, mode), checked

    def prepare(self):
        v = self.values
        d = v["design"]
        if d not in DESIGNERS:
            self.fail(f"design = {d} must be 0 (Riccati) or 1 (Lyapunov)")
        try:
            control.check_mbb(v["u_max"], v["delta"], v["mode"])
        except ValueError as e:
            self.fail(str(e))
        try:
            design = DESIGNERS[d](plant_parameters(self), **weights(self))
        except (ValueError, model.ParameterError) as e:
            self.fail(f"MBB design failed: {e} (parameters set: {self.changed_parameters()})")
        self.K10 = control.gain_tuple(design.K10)
        publish_gain(self, self.K10)
        self.law = (float(v["u_max"]), float(v["delta"]), int(v["mode"]))

    def outputs(self) -> tuple:
        s = self.finite_result(control.dot(self.K10, read_paper_state(self.values)), PAPER_INPUTS)
        return (control.mbb_law(s, *self.law), s)
