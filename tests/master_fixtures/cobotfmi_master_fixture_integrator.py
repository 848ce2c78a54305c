"""Test fixture slave: a scalar integrator without direct feedthrough.

``x' = u`` integrated with explicit Euler over each communication step, so
that the output ``x`` at time ``t`` depends only on inputs of earlier steps.
The slave also counts its steps in the Integer output ``steps`` and, if the
parameter ``fail_at_time`` is non-negative, raises from ``do_step`` once the
current communication point reaches that time (to test error handling).

pythonfmu 0.7.0 writes ``<ModelStructure><Outputs>`` without dependency
information, which a master must read as "may depend on all inputs";
:meth:`to_xml` adds the dependencies declared in ``OUTPUT_DEPENDENCIES``.
"""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class CobotfmiMasterFixtureIntegrator(Fmi2Slave):
    """Scalar explicit-Euler integrator ``x' = u``, no direct feedthrough."""

    description = "cobotfmi master test fixture: integrator"

    #: Output name -> names of the inputs it depends on directly.
    OUTPUT_DEPENDENCIES = {"x": [], "steps": []}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x0 = 1.0
        self.fail_at_time = -1.0
        self.u = 0.0
        self.x = 1.0
        self.steps = 0
        self.register_variable(Real("x0", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Real("fail_at_time", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output))
        self.register_variable(Integer("steps", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))

    def exit_initialization_mode(self):
        self.x = self.x0

    def do_step(self, current_time, step_size):
        if 0.0 <= self.fail_at_time <= current_time + 1e-12:
            self.log(f"integrator gives up at t={current_time:g}")
            raise RuntimeError(f"fixture failure at t={current_time:g}")
        self.x += step_size * self.u
        self.steps += 1
        return True

    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        _add_output_dependencies(root, self.vars, self.OUTPUT_DEPENDENCIES)
        return root


def _add_output_dependencies(root, variables, output_dependencies):
    """Write ``dependencies`` on the ``ModelStructure/Outputs/Unknown`` elements."""
    index_by_name = {v.name: i + 1 for i, v in enumerate(variables.values())}
    for unknown in root.findall("ModelStructure/Outputs/Unknown"):
        output = list(variables.values())[int(unknown.get("index")) - 1]
        inputs = output_dependencies[output.name]
        unknown.set("dependencies", " ".join(str(index_by_name[n]) for n in inputs))
