"""A third-party style pythonfmu FMU (not built on helicosim's layer) with ports of every
FMI 2 type: Real, Integer and Boolean outputs and inputs, an Enumeration-free String output.

Each step: if ``enable``, ``count += gain``; ``level = 0.5 * count``; ``high = count > 10``.
"""

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String


class TypedCounter(Fmi2Slave):
    author = "a third party"
    description = "Counter with Real, Integer, Boolean and String ports"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.gain = 1
        self.enable = True
        self.offset = 0.25
        self.count = 0
        self.level = 0.0
        self.high = False
        self.label = "counter"
        discrete = Fmi2Variability.discrete
        self.register_variable(Integer("gain", causality=Fmi2Causality.input, variability=discrete))
        self.register_variable(Boolean("enable", causality=Fmi2Causality.input, variability=discrete))
        self.register_variable(Real("offset", causality=Fmi2Causality.input))
        self.register_variable(Integer("count", causality=Fmi2Causality.output, variability=discrete))
        self.register_variable(Real("level", causality=Fmi2Causality.output))
        self.register_variable(Boolean("high", causality=Fmi2Causality.output, variability=discrete))
        self.register_variable(String("label", causality=Fmi2Causality.output, variability=discrete))

    def do_step(self, current_time, step_size):
        if self.enable:
            self.count += self.gain
        self.level = 0.5 * self.count + self.offset
        self.high = self.count > 10
        return True
