"""The native Operator role model (runtime/model_operator.c over cobot_operator.c)
against the pythonfmu slave fmi/operator_slave.py OperatorSlave: the same s_dot(t) at every
communication point (to a few ulps, tests/parity.py), the same parameter errors (messages naming the
parameter), and the FMU state round trip."""

import ctypes
import math

import numpy as np
import pytest

from cobotfmi.fmi.operator_slave import OperatorSlave
from native_paths_build import OPERATOR_REALS, OPERATOR_STRINGS, compile_library, declare
from parity import assert_close_ulp

MODEL_OK, MODEL_ERROR = 0, 3
REAL = {name: k for k, name in enumerate(OPERATOR_REALS)}
STRING = {name: k for k, name in enumerate(OPERATOR_STRINGS)}


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    library, _ = compile_library(tmp_path_factory.mktemp("native_operator"))
    return declare(library)


class NativeOperator:
    """One Operator ModelInstance of the harness, with the FMU's start values."""

    def __init__(self, lib, start_time=0.0, **parameters):
        self.lib = lib
        self.mi = lib.harness_instance_new()
        assert self.mi and lib.harness_operator_defaults(self.mi) == 0
        lib.harness_set_time(self.mi, start_time)
        self.set(**parameters)

    def set(self, **parameters):
        for name, value in parameters.items():
            if name in STRING:
                assert self.lib.harness_set_string(self.mi, STRING[name], value.encode()) == 0
            else:
                self.lib.harness_set_real(self.mi, REAL[name], float(value))

    @property
    def speed(self):
        return self.lib.harness_get_real(self.mi, REAL["operator_speed"])

    @property
    def message(self):
        return self.lib.harness_message(self.mi).decode()

    def state(self):
        size = self.lib.model_state_size(self.mi)
        buffer = ctypes.create_string_buffer(size)
        self.lib.model_state_write(self.mi, buffer)
        return buffer.raw

    def close(self):
        self.lib.harness_instance_free(self.mi)
        self.mi = None


def python_operator(start_time=0.0, **parameters):
    slave = OperatorSlave(instance_name="operator")
    for name, value in parameters.items():
        setattr(slave, name, value)
    slave.setup_experiment(start_time)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    return slave


PROFILES = {
    "constant": {"profile": "constant", "speed": 1.7},
    "ramp-paper": {"profile": "ramp"},
    "ramp-custom": {"profile": "ramp", "ramp_low": 0.2, "ramp_high": 3.1, "ramp_peak_time": 1.5,
                    "ramp_end_time": 2.55},
    "ramp-down": {"profile": "ramp", "ramp_low": 2.0, "ramp_high": -0.3, "ramp_peak_time": 0.7,
                  "ramp_end_time": 7.9},
    "table": {"profile": "table", "table_times": "0 1 2.5 4", "table_speeds": "0.5, 2, 2, -1"},
    "table-negative-times": {"profile": "table", "table_times": "-1, 0.3,0.31 9",
                             "table_speeds": "1e-1 7 -2 0.333"},
    "table-one-entry": {"profile": "table", "table_times": "3", "table_speeds": "0.7"},
}


@pytest.mark.parametrize("start_time", [0.0, 0.35, -1.0])
@pytest.mark.parametrize("name", sorted(PROFILES))
def test_speed_at_every_step_is_pythons(lib, name, start_time):
    parameters = PROFILES[name]
    python = python_operator(start_time, **parameters)
    native = NativeOperator(lib, start_time, **parameters)
    try:
        assert lib.model_exit_initialization(native.mi) == MODEL_OK, native.message
        assert_close_ulp(native.speed, python.operator_speed, what="start speed")
        h, t = 0.01, start_time
        speeds = set()
        for _ in range(1100):
            assert python.do_step(t, h)
            assert lib.model_do_step(native.mi, t, h) == MODEL_OK
            assert_close_ulp(native.speed, python.operator_speed, what=f"speed at t = {t + h!r}")
            speeds.add(native.speed)
            t += h
        assert python.error_message is None and lib.harness_log_count(native.mi) == 0
        assert len(speeds) > (1 if parameters["profile"] != "constant" and name != "table-one-entry" else 0)
    finally:
        native.close()


@pytest.mark.parametrize("name", ["ramp-custom", "table-negative-times", "constant"])
def test_output_in_initialization_mode_is_pythons(lib, name):
    """The master reads outputs between enter and exit initialization mode."""
    slave = OperatorSlave(instance_name="operator")
    for key, value in PROFILES[name].items():
        setattr(slave, key, value)
    slave.setup_experiment(0.35)
    slave.enter_initialization_mode()
    native = NativeOperator(lib, 0.35, **PROFILES[name])
    try:
        assert lib.model_calculate_outputs(native.mi) == MODEL_OK
        assert_close_ulp(native.speed, slave.operator_speed, what="speed in initialization mode")
        assert native.speed != 1.0  # not the start value
        native.set(profile="table", table_times="0 1", table_speeds="2")
        assert lib.model_calculate_outputs(native.mi) == MODEL_ERROR
        assert native.message == ("Operator: speed table needs equally long 1-D times and speeds, "
                                  "got shapes (2,) and (1,)")
    finally:
        native.close()


def test_knots_and_ends_are_exact(lib):
    native = NativeOperator(lib, profile="table", table_times="0 1 2", table_speeds="1 3 2")
    try:
        assert lib.model_exit_initialization(native.mi) == MODEL_OK
        for t, expected in [(-5.0, 1.0), (0.0, 1.0), (0.5, 2.0), (1.0, 3.0), (1.5, 2.5), (2.0, 2.0),
                            (1e9, 2.0)]:
            assert lib.model_do_step(native.mi, t, 0.0) == MODEL_OK
            assert native.speed == expected
    finally:
        native.close()


BAD = {
    "unknown-profile": {"profile": "sine"},
    "empty-profile": {"profile": ""},
    "profile-quoted": {"profile": "it's"},
    "table-times-garbage": {"profile": "table", "table_times": "0 1 two"},
    "table-speeds-garbage": {"profile": "table", "table_speeds": "1;2"},
    "table-unequal": {"profile": "table", "table_times": "0 1", "table_speeds": "1"},
    "table-empty": {"profile": "table", "table_times": "", "table_speeds": " "},
    "table-not-increasing": {"profile": "table", "table_times": "0 1 1", "table_speeds": "1 2 3"},
    "table-decreasing": {"profile": "table", "table_times": "0 2 1.5", "table_speeds": "1 2 3"},
    "table-nan": {"profile": "table", "table_times": "0 1", "table_speeds": "1 nan"},
    "table-inf-time": {"profile": "table", "table_times": "0 inf", "table_speeds": "1 2"},
    "ramp-peak-after-end": {"profile": "ramp", "ramp_peak_time": 9.0},
    "ramp-peak-at-zero": {"profile": "ramp", "ramp_peak_time": 0.0},
    "ramp-nan": {"profile": "ramp", "ramp_high": math.nan},
    "constant-inf": {"profile": "constant", "speed": math.inf},
    "constant-nan": {"profile": "constant", "speed": math.nan},
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_parameters_give_model_error_with_pythons_message(lib, name):
    python = python_operator(**BAD[name])
    native = NativeOperator(lib, **BAD[name])
    try:
        assert python.error_message is not None
        assert lib.model_exit_initialization(native.mi) == MODEL_ERROR
        assert lib.harness_log_status(native.mi) == MODEL_ERROR
        assert native.message == python.error_message
        assert lib.model_do_step(native.mi, 0.0, 0.1) == MODEL_ERROR
        assert native.message == "Operator: not initialised"
    finally:
        native.close()


def test_step_before_initialisation_and_after_reset_is_an_error(lib):
    native = NativeOperator(lib)
    try:
        assert lib.model_do_step(native.mi, 0.0, 0.1) == MODEL_ERROR
        assert native.message == "Operator: not initialised"
        assert lib.model_exit_initialization(native.mi) == MODEL_OK
        assert lib.model_do_step(native.mi, 0.0, 0.1) == MODEL_OK
        lib.model_reset(native.mi)
        assert lib.model_do_step(native.mi, 0.1, 0.1) == MODEL_ERROR
        assert lib.model_exit_initialization(native.mi) == MODEL_OK
        assert native.speed == 1.0
    finally:
        native.close()


def test_bad_parameters_keep_the_previous_profile(lib):
    """As OperatorSlave._build keeps its component when the new parameters fail."""
    native = NativeOperator(lib, profile="constant", speed=2.5)
    try:
        assert lib.model_exit_initialization(native.mi) == MODEL_OK
        native.set(profile="table", table_times="0 1", table_speeds="3")
        assert lib.model_exit_initialization(native.mi) == MODEL_ERROR
        assert lib.model_do_step(native.mi, 0.0, 0.5) == MODEL_OK
        assert native.speed == 2.5
    finally:
        native.close()


def test_state_round_trip_restores_time_and_rebuilds_from_parameters(lib):
    parameters = PROFILES["ramp-custom"]
    native = NativeOperator(lib, **parameters)
    other = NativeOperator(lib, profile="constant", speed=9.0)
    try:
        assert lib.model_exit_initialization(native.mi) == MODEL_OK
        assert lib.model_do_step(native.mi, 0.0, 0.8) == MODEL_OK
        saved, saved_speed = native.state(), native.speed
        assert lib.model_do_step(native.mi, 0.8, 1.0) == MODEL_OK
        assert native.speed != saved_speed
        assert lib.model_state_read(native.mi, saved, len(saved)) == MODEL_OK
        assert native.speed == saved_speed
        assert lib.model_do_step(native.mi, 0.8, 1.0) == MODEL_OK
        # Another instance: the layer restores the parameters first, then the model state.
        other.set(**parameters)
        assert lib.model_state_read(other.mi, saved, len(saved)) == MODEL_OK
        assert other.speed == saved_speed
        assert lib.model_do_step(other.mi, 0.8, 1.0) == MODEL_OK
        assert other.speed == native.speed
        python = python_operator(**parameters)
        python.do_step(0.0, 0.8)
        python.do_step(0.8, 1.0)
        assert_close_ulp(other.speed, python.operator_speed, what="speed after the restore")
    finally:
        native.close()
        other.close()


def test_state_of_an_uninitialised_instance_leaves_the_model_as_it_is(lib):
    fresh = NativeOperator(lib)
    native = NativeOperator(lib, speed=3.0)
    try:
        saved = fresh.state()
        assert lib.model_exit_initialization(native.mi) == MODEL_OK
        assert lib.model_state_read(native.mi, saved, len(saved)) == MODEL_OK
        assert lib.model_do_step(native.mi, 0.0, 0.1) == MODEL_OK and native.speed == 3.0
    finally:
        fresh.close()
        native.close()


@pytest.mark.parametrize("damage", ["short", "long", "flag", "time-nan"])
def test_bad_state_bytes_are_rejected(lib, damage):
    native = NativeOperator(lib)
    try:
        assert lib.model_exit_initialization(native.mi) == MODEL_OK
        state = np.frombuffer(native.state(), dtype=np.float64).copy()
        if damage == "flag":
            state[0] = 0.5
        elif damage == "time-nan":
            state[1] = math.nan
        raw = state.tobytes()
        raw = {"short": raw[:-1], "long": raw + b"\0"}.get(damage, raw)
        assert lib.model_state_read(native.mi, raw, len(raw)) == MODEL_ERROR
        assert native.message.startswith("Operator: ")
        expected = "bytes" if damage in ("short", "long") else "corrupt"
        assert expected in native.message
    finally:
        native.close()
