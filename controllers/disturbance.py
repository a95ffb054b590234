"""Disturbance FMU: the paper's pulse and gust loads as a source (no inputs).

kind 0 none, 1 pulse P_m (1 - tau/t_p)[H(tau) - H(tau - r t_p)], 2 step P_m H(tau),
3 sharp-edged gust w_0 H(tau), 4 graded gust (w_0/2)(1 - cos(2 pi tau V/L_g)) over
the gust length L_g; tau = t - t_0 (wingflap.physics.loads). Interface:
fmu_src/Disturbance/model.toml (the native FMU's). Outputs after a step are the
values at t + h, right-continuous (the value that holds from t + h on); f_b_dot and
w_G_dot are the right derivatives, what a master needs for first-order hold.
The parameters are checked once per change (fmu_common: prepare), the four values
computed with scalar math (wingflap.physics.loads.load_function) once per time point.
"""

from fmu_common import STEP, WingflapSlave

from wingflap.physics import loads


class Disturbance(WingflapSlave):
    extra_state = ("time",)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.declare("Disturbance")
        self.at = None  # the load as a function of time, built by prepare()

    def prepare(self):
        """Check the parameters and build the scalar load function, once per change."""
        v = self.values
        try:
            self.at = loads.load_function(
                v["kind"], P_m=v["P_m"], t_p=v["t_p"], r=v["r"], w_0=v["w_0"], L_g=v["L_g"], V=v["V"], t_0=v["t_0"]
            )
        except ValueError as e:
            self.fail(str(e))

    def outputs(self) -> tuple:
        # all four at once, cached until the time (do_step) or a parameter changes
        return self.at(self.time)

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        super().setup_experiment(start_time, stop_time, tolerance)  # the state guard
        self.time = float(start_time)
        self._out = None

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self.fmi_state is not STEP:  # the state guard's one test per step
            self.refuse_step()
        # Outputs are functions of time: after the step they are the values at t + h.
        self.time = float(current_time) + float(step_size)
        self._out = None
        return True
