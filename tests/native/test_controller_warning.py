"""A controller step that bounds its command near the singularity returns fmi2Warning.

T . T_p below singularity_threshold (det M = -T . T_p, eq. 29): the command is bounded
and the results may be inaccurate. The step that starts bounding it logs a Warning and
returns fmi2Warning (FMI 2.0: "things are not quite right, but the computation can
continue"), on both backends; a step with nothing new to say returns fmi2OK.
"""

import shutil

import pytest

from native_fmi_support import native_models  # noqa: F401  (session fixture)
from native_fmi_support import OK, WARNING, drive

#: the unicycle heading along y (phi = pi/2) on a path along x: T . T_p = 0
ACROSS = [["set", "path_type", "line"], ["set", "path_direction[1]", 1.0], ["set", "path_direction[2]", 0.0],
          ["set", "R[1]", 0.0], ["set", "R[2]", 0.0], ["set", "phi[1]", 1.5707963267948966],
          ["set", "operator_speed", 0.5]]


@pytest.mark.parametrize("backend", ["pythonfmu", "native"])
def test_bounded_command_step_returns_warning(request, tmp_path, backend):
    if backend == "native" and shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler: the native FMUs cannot be built")
    directory = request.getfixturevalue("models" if backend == "pythonfmu" else "native_models")
    actions = ([["instantiate"], ["setup"]] + ACROSS + [["enter"], ["exit"], ["step", 0.0, 0.01],
               ["step", 0.01, 0.01], ["terminate"], ["free"]])
    reports = drive(directory / "UnicycleController.fmu", tmp_path, actions)
    first, second = reports[len(ACROSS) + 4:len(ACROSS) + 6]
    warnings = [text for status, text in first["log"] if status == WARNING]
    assert first["status"] == WARNING, f"{backend}: the bounding step returned {first['status']}: {first['log']}"
    assert any("below the singularity threshold" in text and "bounded" in text for text in warnings), first["log"]
    assert second["status"] == OK, second   # turned within 10 ms: "the singularity margin has recovered"
    assert all(r["status"] == OK for r in reports[:len(ACROSS) + 4] + reports[-2:])
