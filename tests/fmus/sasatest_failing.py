"""Test FMU that fails on purpose: doStep returns an error once time reaches fail_at, and its output
turns NaN once time reaches nan_at."""
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status


class sasatest_failing(Fmi2Slave):
    author = "sasa tests"
    description = "fails at a given time"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.fail_at = 1e300
        self.nan_at = 1e300
        self.y = 0.0
        self.count = 0
        self.register_variable(Real("fail_at", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("nan_at", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))
        self.register_variable(Integer("count", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete, initial=Fmi2Initial.exact))

    def do_step(self, current_time, step_size):
        t = current_time + step_size
        if t >= self.fail_at - 1e-12:
            self.log(f"deliberate failure at t = {t}", Fmi2Status.error)
            return False
        self.y = float("nan") if t >= self.nan_at - 1e-12 else t
        self.count += 1
        return True
