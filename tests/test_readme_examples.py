"""The README's "Declare your own cobot" runs as written: its first code block (the
two-wheel cart of examples/two_wheel_cart.py) and its force-driven block added to it,
executed as one file; every scenario they declare builds, and a short
reference run of each force-driven one keeps the energy balance."""

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from cobotfmi.architecture import load_architecture

ROOT = Path(__file__).resolve().parents[1]


def declare_section():
    text = (ROOT / "README.md").read_text()
    section = text.split("## Declare your own cobot", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```python\n(.*?)```", section, re.S)


@pytest.fixture(scope="module")
def declared(tmp_path_factory):
    """(architecture, module) of the README's blocks written to a file and loaded."""
    blocks = declare_section()
    assert len(blocks) == 2, "expected the declaration and the force-driven scenarios"
    path = tmp_path_factory.mktemp("readme") / "readme_cobot.py"
    path.write_text("\n".join(blocks))
    return load_architecture(path)


def test_the_readme_shows_the_force_driven_fields():
    force_block = declare_section()[1]
    for field in ("drive=", "mass=", "damping=", "rotational_inertia=", "v_start", "mode=",
                  "walls=", '"hand"', "stiffness", "force_limit"):
        assert field in force_block, field


def test_every_declared_scenario_builds(declared):
    _, module = declared
    assert set(module.SCENARIOS) == {"cart-circle", "cart-free", "unicycle-hand"}
    for scenario in module.SCENARIOS.values():
        scenario.build()


@pytest.mark.parametrize("name", ["cart-free", "unicycle-hand"])
def test_the_force_driven_examples_run(declared, name):
    from cobotfmi.simulate import simulate_reference
    scenario = dataclasses.replace(declared[1].SCENARIOS[name], duration=1.0)
    result = simulate_reference(scenario)
    E, W, D = (np.asarray(result[c]) for c in ("kinetic_energy", "work", "dissipation"))
    assert np.all(np.isfinite(E)) and W[-1] > 0.0
    assert abs((E[-1] - E[0]) - (W[-1] - D[-1])) <= 1e-6 * max(1.0, W[-1])
