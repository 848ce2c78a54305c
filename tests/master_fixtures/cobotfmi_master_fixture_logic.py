"""Test fixture slave: Integer and Boolean signals with direct feedthrough.

``count_out = count_in + offset`` and ``active = enable != invert``, both
computed when read (direct feedthrough, declared in ``<ModelStructure>``
by :meth:`to_xml`, which pythonfmu 0.7.0 leaves out).
"""

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer


class CobotfmiMasterFixtureLogic(Fmi2Slave):
    """Integer offset and Boolean (optionally inverted) pass-through."""

    description = "cobotfmi master test fixture: Integer/Boolean logic"

    #: Output name -> names of the inputs it depends on directly.
    OUTPUT_DEPENDENCIES = {"count_out": ["count_in"], "active": ["enable"]}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.offset = 0
        self.invert = False
        self.count_in = 0
        self.enable = False
        self.register_variable(Integer("offset", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed))
        self.register_variable(Boolean("invert", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed))
        self.register_variable(Integer("count_in", causality=Fmi2Causality.input,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Boolean("enable", causality=Fmi2Causality.input,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Integer("count_out", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete,
                                       getter=lambda: self.count_in + self.offset))
        self.register_variable(Boolean("active", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete,
                                       getter=lambda: self.enable != self.invert))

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
