"""Every output of every FMU is finite in every built-in scenario, on both backends.

Result writers and some tools refuse inf and NaN; an FMU output must be a number. Where
an output has nothing to report (wall_distance without walls, in the modes 'path' and
'free') it gives a documented finite value (wall_distance: 0, with contact_count 0).
Each scenario runs through the project's engine at 1 ms recording every output of every
component every 10 ms.
"""

import dataclasses
import shutil

import numpy as np
import pytest

from cobotfmi.cosim import run_system, scenario_system
from cobotfmi.scenarios import FORCE_SCENARIOS, SCENARIOS
from native_fmi_support import native_models  # noqa: F401  (session fixture)

BUILT_IN = {**SCENARIOS, **FORCE_SCENARIOS}


@pytest.mark.parametrize("backend", ["pythonfmu", "native"])
@pytest.mark.parametrize("key", sorted(BUILT_IN))
def test_every_output_is_finite(request, key, backend):
    if backend == "native" and shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler: the native FMUs cannot be built")
    directory = request.getfixturevalue("models" if backend == "pythonfmu" else "native_models")
    description = dataclasses.replace(scenario_system(BUILT_IN[key], 0.001, 0.01, directory),
                                      output_variables=None)   # every output of every component
    result = run_system(description, quiet=True)
    assert len(result.columns) > 40, result.columns   # not vacuous: all outputs, not the default few
    bad = [column for column in result.columns if not np.all(np.isfinite(np.asarray(result[column], float)))]
    assert not bad, f"{key} ({backend}): not finite in {bad}"
