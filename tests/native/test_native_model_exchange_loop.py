"""The closed loop of model-exchange FMUs in the project's engine: one scipy solver.

An all-model-exchange run of jib-line, jib-circle and scooter-helix (native Operator,
Cobot and Controller FMUs, ``kind = "me"``) is the paper's continuous-time system, as
the reference simulator integrates it: they agree to 1e-8 m (the co-simulation at 1 ms
is 7e-4 to 9e-4 m off, first order in the step, because the controller's rates are
held). The TOML system format says the kind; a system of both kinds is refused with a
message, and so is an unknown kind.
"""

import numpy as np
import pytest

from cobotfmi.cosim import SystemDescriptionError, load_system, simulate_fmi, system_toml
from cobotfmi.scenarios import SCENARIOS
from cobotfmi.simulate import simulate_reference
from native_fmi_support import native_models  # noqa: F401  (session fixture)

CLOSED_LOOP = 1e-8   # m


@pytest.mark.parametrize("key", ["jib-line", "jib-circle", "scooter-helix"])
def test_all_model_exchange_loop_matches_the_reference_simulator(native_models, key):
    scenario = SCENARIOS[key]
    me = simulate_fmi(scenario, models_dir=native_models, kind="me", tolerance=1e-10)
    reference = simulate_reference(scenario)
    assert me.engine == "fmi-me" and len(me.data) == len(reference.data)
    assert np.allclose(me["time"], reference["time"], rtol=0, atol=1e-12)
    n = scenario.architecture.maps().TASK_DIMENSION
    worst = {}
    for column in [f"R[{k}]" for k in range(1, n + 1)] + ["s_p", "s"]:
        worst[column] = float(np.max(np.abs(me[column] - reference[column])))
    print(f"{key}: {worst}, {me.wall_time:.2f} s wall for {scenario.duration} s")
    assert max(worst.values()) <= CLOSED_LOOP, worst


def test_toml_system_says_the_kind_of_each_component(native_models, tmp_path):
    text = system_toml(SCENARIOS["jib-line"], kind="me")
    assert text.count('kind = "me"') == 3
    path = tmp_path / "jib-line.toml"
    path.write_text(text)
    description = load_system(path, models_dir=native_models)
    assert {c.kind for c in description.components.values()} == {"me"}


def test_unknown_kind_is_refused(tmp_path):
    text = system_toml(SCENARIOS["jib-line"]).replace('fmu = "Operator.fmu"',
                                                      'fmu = "Operator.fmu"\nkind = "hybrid"')
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(SystemDescriptionError, match=r"kind = 'hybrid'; expected one of \['cs', 'me'\]"):
        load_system(path)


def test_a_system_of_both_kinds_is_refused_with_a_message(native_models):
    with pytest.raises(SystemDescriptionError, match="a system of both kinds is not supported yet"):
        simulate_fmi(SCENARIOS["jib-line"], models_dir=native_models,
                     kind={"plant": "me", "controller": "cs", "operator": "cs"})


def test_export_ssp_marks_model_exchange_components_and_validates(native_models, tmp_path):
    import re
    import zipfile

    from cobotfmi.cosim import scenario_system
    from cobotfmi.ssp.export import write_ssp
    from cobotfmi.ssp.validation import validate_ssp
    description = scenario_system(SCENARIOS["jib-line"], models_dir=native_models,
                                  kind={"plant": "me", "controller": "me", "operator": "cs"})
    path = write_ssp(description, tmp_path / "jib-line.ssp", native_models)
    ssd = zipfile.ZipFile(path).read("SystemStructure.ssd").decode()
    components = re.findall(r"<ssd:Component [^>]*>", ssd)
    assert sum('implementation="ModelExchange"' in c for c in components) == 2
    assert not any('implementation' in c for c in components if 'name="operator"' in c)
    assert validate_ssp(path) == []
