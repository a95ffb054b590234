"""Disturbance FMU: the paper's pulse and gust loads as a source (no inputs).

kind 0 none, 1 pulse P_m (1 - tau/t_p)[H(tau) - H(tau - r t_p)], 2 step P_m H(tau),
3 sharp-edged gust w_0 H(tau), 4 graded gust (w_0/2)(1 - cos(2 pi tau V/L_g)) over
the gust length L_g; tau = t - t_0 (wingflap.loads). Outputs after a step are the
values at t + h, right-continuous (the value that holds from t + h on); f_b_dot and
w_G_dot are the right derivatives, what a master needs for first-order hold.
The parameters are checked once per change (fmu_common: prepare), the four values
computed with scalar math (wingflap.loads.load_function) once per time point.
"""
from fmu_common import STEP, WingflapSlave

from wingflap import loads
from wingflap import variables as decl


class Disturbance(WingflapSlave):
    description = ("Blast, sonic-boom (N-wave), step pulse, sharp-edged and 1-cos gust loads "
                   "f_b(t), w_G(t) with their time derivatives")
    extra_state = ("time",)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.integer_parameter("kind", 1, "0 none, 1 pulse (r), 2 step pulse, 3 sharp-edged gust, 4 graded 1-cos gust")
        self.parameter("P_m", 100.0, "peak pulse load per unit span (N/m, positive down)")
        self.parameter("t_p", 0.1, "pulse length parameter (s): the load falls to 0 at t_0 + t_p")
        self.parameter("r", 1.0, "pulse shape: 1 explosive blast, 2 symmetric sonic boom, 1 < r < 2 asymmetric N-wave")
        self.parameter("w_0", 1.0, "gust amplitude (m/s, positive up): step value or 1-cos peak")
        self.parameter("L_g", 25.0, "graded gust length (m); duration L_g / V")
        self.parameter("V", decl.default_parameters()["V"], "flight speed that carries the section through the gust (m/s); set it equal to the plant's V")
        self.parameter("t_0", 0.0, "onset time of the load (s)")
        for name, desc in (("f_b", "pulse load per unit span (N/m, positive down)"),
                           ("f_b_dot", "right time derivative of f_b (N/(m.s)), for first-order hold"),
                           ("w_G", "vertical gust velocity (m/s, positive up)"),
                           ("w_G_dot", "right time derivative of w_G (m/s2), for first-order hold")):
            self.output(name, desc)
        self.at = None     # the load as a function of time, built by prepare()

    def prepare(self):
        """Check the parameters and build the scalar load function, once per change."""
        v = self.values
        try:
            self.at = loads.load_function(v["kind"], P_m=v["P_m"], t_p=v["t_p"], r=v["r"],
                                          w_0=v["w_0"], L_g=v["L_g"], V=v["V"], t_0=v["t_0"])
        except ValueError as e:
            self.fail(str(e))

    def outputs(self) -> tuple:
        # all four at once, cached until the time (do_step) or a parameter changes
        return self.at(self.time)

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        super().setup_experiment(start_time, stop_time, tolerance)   # the state guard
        self.time = float(start_time)
        self._out = None

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self.fmi_state is not STEP:     # the state guard's one test per step
            self.refuse_step()
        # Outputs are functions of time: after the step they are the values at t + h.
        self.time = float(current_time) + float(step_size)
        self._out = None
        return True
