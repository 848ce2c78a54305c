"""One table of misuse cases, run on both backends: the same status from the same call.

Each case is a list of FMI calls on one FMU and the status a master must see from each
(0 fmi2OK, 3 fmi2Error), on the pythonfmu FMU and on the native one alike. A value a
setter refuses (NaN, inf, outside [min, max], a fixed parameter after initialisation,
an unknown value reference) is an error of that call, with a log message naming the
variable; nothing is stored and the run goes on. An invalid set-up is an error of the
call that finds it, and every step after it is refused. Runs in separate processes
(native_harness.py), so that a crash fails the case instead of killing pytest.
"""

import shutil

import pytest

from native_fmi_support import native_models  # noqa: F401  (session fixture)
from native_fmi_support import ERROR, OK, drive, errors_in

START = [["instantiate"], ["setup"]]
INITIALIZE = START + [["enter"], ["exit"]]
END = [["terminate"], ["free"]]
STEP = [["step", 0.0, 0.001]]
NEXT = [["step", 0.001, 0.001]]


def _refused_input(name, value):
    """After a step, set a non-finite input: refused, the held value kept, the run goes on."""
    return (INITIALIZE + STEP + [["get", name], ["set", name, value], ["get", name]] + NEXT + END,
            [OK] * 6 + [ERROR] + [OK] * 4, 6, [f"'{name}' = {value}", "not a finite number"])


#: case -> (FMU, actions, the status of each action, the action that fails, what its
#: fmi2Error message names)
CASES = {
    **{f"controller-speed-{v}": ("JibController.fmu", *_refused_input("operator_speed", v))
       for v in ("nan", "inf", "-inf")},
    **{f"controller-R-{v}": ("UnicycleController.fmu", *_refused_input("R[1]", v)) for v in ("nan", "inf")},
    **{f"plant-steering-rate-{v}": ("ScooterCobot.fmu", *_refused_input("steering_rate[2]", v))
       for v in ("nan", "-inf")},
    "plant-force-nan": ("UnicycleCobot.fmu", *_refused_input("operator_force[1]", "nan")),
    "nan-parameter": ("JibCobot.fmu", START + [["set", "noise_phi[1]", "nan"], ["enter"], ["exit"]] + STEP + END,
                      [OK, OK, ERROR, OK, OK, OK, OK, OK], 2, ["'noise_phi[1]' = nan", "not a finite number"]),
    "parameter-below-min": ("JibCobot.fmu", START + [["set", "rho", -1.0], ["enter"], ["exit"]] + STEP + END,
                            [OK, OK, ERROR, OK, OK, OK, OK, OK], 2, ["'rho' = -1", "is outside [min, max]"]),
    "fixed-parameter-after-initialization": (
        "JibCobot.fmu", INITIALIZE + [["set", "rho", 2.0]] + STEP + END, [OK] * 4 + [ERROR] + [OK] * 3, 4,
        ["'rho'", "cannot be set in phase"]),
    "output-set": ("JibController.fmu", INITIALIZE + [["set", "steering_rate[1]", 1.0]] + STEP + END,
                   [OK] * 4 + [ERROR] + [OK] * 3, 4, ["'steering_rate[1]'"]),
    "unknown-value-reference-set": ("Operator.fmu", INITIALIZE + [["set_vr", "Real", 9999, 1.0]] + STEP + END,
                                    [OK] * 4 + [ERROR] + [OK] * 3, 4, ["unknown value reference 9999"]),
    "unknown-value-reference-get": ("JibCobot.fmu", INITIALIZE + [["get_vr", 9999]] + STEP + END,
                                    [OK] * 4 + [ERROR] + [OK] * 3, 4, ["unknown value reference 9999"]),
    "step-before-initialization": ("JibCobot.fmu", START + STEP + [["free"]], [OK, OK, ERROR, OK], 2,
                                   ["fmi2DoStep"]),
    "step-in-initialization-mode": ("JibCobot.fmu", START + [["enter"]] + STEP + [["free"]],
                                    [OK, OK, OK, ERROR, OK], 3, ["fmi2DoStep"]),
    "invalid-path-type": ("JibController.fmu", START + [["set", "path_type", "ellipse"], ["enter"], ["exit"]]
                          + STEP + [["free"]], [OK, OK, OK, OK, ERROR, ERROR, OK], 4,
                          ["path_type = 'ellipse'", "'line', 'circle', 'helix', 'spline'"]),
    "poles-in-the-right-half-plane": ("JibController.fmu", START + [["set", "pole_1_real", 2.0], ["enter"],
                                                                    ["exit"]] + STEP + [["free"]],
                                      [OK, OK, OK, OK, ERROR, ERROR, OK], 4, ["open left half-plane"]),
}


def directory_of(request, backend):
    if backend == "native" and shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler: the native FMUs cannot be built")
    return request.getfixturevalue("models" if backend == "pythonfmu" else "native_models")


@pytest.mark.parametrize("backend", ["pythonfmu", "native"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_misuse_gives_the_same_status_from_the_same_call(request, tmp_path, case, backend):
    fmu, actions, expected, failing, fragments = CASES[case]
    reports = drive(directory_of(request, backend) / fmu, tmp_path, actions)
    got = [r["status"] for r in reports]
    assert got == expected, f"{backend}: statuses {got}, expected {expected} for {actions}"
    messages = errors_in(reports[failing])
    for fragment in fragments:
        assert any(fragment in m for m in messages), f"{backend}: {fragment!r} not in {messages}"
    gets = [r["value"] for r in reports if r["action"][0] == "get"]
    if len(gets) == 2:
        assert gets[0] == gets[1], f"{backend}: the refused value was stored ({gets})"
