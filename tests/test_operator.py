"""Operator models of the path speed s_dot(t)."""

import pytest

from cobotfmi.core.errors import CobotValueError
from cobotfmi.core.operator import make_operator


def test_paper_ramp():
    ramp = make_operator({"type": "ramp"})
    assert [ramp(t) for t in (0, 2, 4, 6, 8, 12)] == pytest.approx([0.5, 1.5, 2.5, 1.5, 0.5, 0.5])


def test_table_interpolates_and_holds():
    table = make_operator({"type": "table", "times": [1, 2, 4], "speeds": [1, 3, -1]})
    assert [table(t) for t in (0, 1.5, 3, 5)] == pytest.approx([1, 2, 1, -1])


def test_constant():
    assert make_operator({"type": "constant", "speed": 0.7})(123.0) == 0.7


@pytest.mark.parametrize("spec, match", [
    ({"type": "table", "times": [0, 0], "speeds": [1, 2]}, "strictly increasing"),
    ({"type": "table", "times": [0, 1], "speeds": [1]}, "equally long"),
    ({"type": "constant", "speed": float("nan")}, "finite"),
    ({"type": "jog"}, "unknown operator type"),
    ({"type": "constant", "velocity": 1}, "unexpected keyword"),
], ids=["times-not-increasing", "length-mismatch", "nan-speed", "unknown", "bad-key"])
def test_bad_operator_specs(spec, match):
    with pytest.raises(CobotValueError, match=match):
        make_operator(spec)
