"""Toy first-order plant x' = -a x + u, integrated exactly under zero-order hold of u (test FMU)."""
import math

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real


class sasatest_toyplant(Fmi2Slave):
    author = "sasa tests"
    description = "x' = -a x + u, exact ZOH step"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.a = 2.0
        self.x0 = 0.0
        self.u = 0.0
        self.x = 0.0
        self.steps = 0
        self.register_variable(Real("a", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("x0", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))
        self.register_variable(Integer("steps", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete, initial=Fmi2Initial.exact))

    def exit_initialization_mode(self):
        self.x = self.x0

    def do_step(self, current_time, step_size):
        e = math.exp(-self.a * step_size)
        self.x = e * self.x + (1.0 - e) / self.a * self.u
        self.steps += 1
        return True
