"""Toy proportional controller u = k (r - x), direct feedthrough (test FMU)."""
from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class sasatest_toycontroller(Fmi2Slave):
    author = "sasa tests"
    description = "u = k (r - x)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 1.0
        self.r = 0.0
        self.x = 0.0
        self.enabled = True
        self.register_variable(Real("k", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Boolean("enabled", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        self.register_variable(Real("r", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.input))
        self.register_variable(Real("u", causality=Fmi2Causality.output, initial=Fmi2Initial.exact,
                                    getter=lambda: self.k * (self.r - self.x) if self.enabled else 0.0))

    def do_step(self, current_time, step_size):
        return True
