"""Test fixture slave: a scalar gain with direct feedthrough, ``y = k * u``.

The output is computed when it is read, so it reflects the input set in the
same communication point (true direct feedthrough).  :meth:`to_xml` declares
that dependency in ``<ModelStructure>`` (pythonfmu 0.7.0 omits it).
"""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class CobotfmiMasterFixtureGain(Fmi2Slave):
    """Static gain ``y = k * u`` with direct feedthrough from ``u`` to ``y``."""

    description = "cobotfmi master test fixture: gain"

    #: Output name -> names of the inputs it depends on directly.
    OUTPUT_DEPENDENCIES = {"y": ["u"]}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 1.0
        self.u = 0.0
        self.register_variable(Real("k", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    getter=lambda: self.k * self.u))

    def do_step(self, current_time, step_size):
        return True

    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        index_by_name = {v.name: i + 1 for i, v in enumerate(self.vars.values())}
        for unknown in root.findall("ModelStructure/Outputs/Unknown"):
            output = list(self.vars.values())[int(unknown.get("index")) - 1]
            inputs = self.OUTPUT_DEPENDENCIES[output.name]
            unknown.set("dependencies", " ".join(str(index_by_name[n]) for n in inputs))
        return root
