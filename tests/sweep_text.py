"""The small closed-loop sweep scenario the sweep and store tests share (plant + rate feedback + blast)."""

BASE = """
name = "{name}"
record = ["plant.h", "plant.alpha", "plant.u"]
[master]
stop = 0.1
step = 0.002
[parameters]
zeta_beta = 0.02
[fmu.plant]
fmu = "WingFlap"
[fmu.ctrl]
fmu = "VelocityFeedback"
parameters = {{ g_h = 15.0, g_alpha = 15.0 }}
[fmu.load]
fmu = "Disturbance"
parameters = {{ kind = 2, P_m = "1 lbf/ft" }}
[[connection]]
from = "plant.h_dot"
to = "ctrl.h_dot"
[[connection]]
from = "plant.alpha_dot"
to = "ctrl.alpha_dot"
[[connection]]
from = "ctrl.u"
to = "plant.u"
[[connection]]
from = "load.f_b"
to = "plant.f_b"
[[case]]
label = "open"
remove = ["ctrl"]
[[case]]
label = "closed"
"""

GRID = """
[results]
store = "parquet"
[sweep]
[sweep.parameters]
V = { from = "0.8 V_F", to = "1.05 V_F", num = 3 }
"load.P_m" = { values = ["0.5 lbf/ft", "1 lbf/ft"], label = "P_m" }
"""


def text(name="store_test", sweep=GRID):
    return BASE.format(name=name) + sweep
