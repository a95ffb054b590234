"""Template: a controller FMU of your own, written in Python (pythonfmu 0.7.0).

Copy this file, rename the class and the script, change the law, then build:

    python build_fmu.py --python path/to/my_slave.py [--dist DIR]

which writes DIR/<ClassName>.fmu (default DIR: dist/), here PitchRateDamper.fmu,
with a repaired modelDescription.xml (units, dependencies, InitialUnknowns: see
wingflap/fmus/description.py). Use it in a scenario by its path:

    [fmu.ctrl]
    fmu = "dist/PitchRateDamper.fmu"     # relative to the scenario file
    parameters = { k = 5.0 }
    [[connection]]
    from = "plant.alpha_dot"
    to = "ctrl.alpha_dot"
    [[connection]]
    from = "ctrl.u"
    to = "plant.u"

The law here: proportional feedback of the pitch rate on the flap hinge moment,
u = -k alpha_dot (k > 0 adds damping to the pitch motion near the flutter speed,
docs/controllers.md). The FMU runs wherever a pythonfmu FMU runs
(docs/models/pythonfmu.md): in Python hosts (fmpy, this project's master,
libcosimpy) directly, in C/Java hosts only with the preload recipe.

Rules of the game (fmu_common.WingflapSlave does the FMI side: the state
machine, caching, FMU state, error reporting):
- Register variables in __init__, in the value-reference order you want.
  Units are SI names of fmu_src/common/units.toml (the build refuses others:
  add a new unit there). Give every output the inputs it depends on
  (``depends_on``): a master orders the steps by it; [] for an output that
  depends on no input; leave it out and the output is said to depend on all.
- ``prepare()`` runs at the end of initialisation and again after a parameter
  changed: check the parameters there (``self.fail(message)`` refuses the call
  and logs the message) and precompute what the law needs.
- ``outputs()`` returns a tuple with one float per output, in registration
  order; it runs at most once per change of the inputs, parameters or time.
- Values are in ``self.values`` (name -> value), so that fmi2Get/SetFMUstate
  save and restore everything; keep other state in attributes listed in the
  class attribute ``extra_state``.
- The script's module name and the class name must not be those of the
  built-in FMUs (lqr, mbb, ...; LQR, MBB, ...): pythonfmu loads every slave
  module into the host's one Python interpreter, by name.
"""

import math

from fmu_common import WingflapSlave


class PitchRateDamper(WingflapSlave):
    # Optional: state beyond self.values for fmi2GetFMUstate (names of attributes).
    extra_state = ()

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # The model description's text (pythonfmu writes it into modelDescription.xml).
        self.description = "Pitch-rate feedback u = -k alpha_dot on the flap hinge moment"
        # A tunable parameter: settable between steps too (prepare() then runs again).
        self.parameter("k", 5.0, "pitch rate gain (N.m/m of hinge moment per rad/s)", tunable=True, unit="N.m.s/m/rad")
        # The one input, named like the plant output it is connected to.
        self.input("alpha_dot", "pitch rate from the plant (rad/s, nose up)", unit="rad/s")
        # The output feeds through from alpha_dot (u reacts within the step).
        self.output(
            "u", "flap hinge moment command (N.m/m, trailing edge down)", unit="N.m/m", depends_on=["alpha_dot"]
        )
        self.k = 5.0

    def prepare(self):
        # NaN parameters are refused before this runs; here the law's own rule.
        k = self.values["k"]
        if not math.isfinite(k):
            self.fail(f"k = {k} is not finite")
        self.k = k

    def outputs(self) -> tuple:
        u = -self.k * self.values["alpha_dot"]
        # A non-finite input gives a non-finite u: refuse it, naming the input.
        return (self.finite_result(u, ["alpha_dot"]),)
