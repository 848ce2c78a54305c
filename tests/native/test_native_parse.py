"""The native number/point list parser (runtime/cobot_parse.c) against core/parameters.py
parse_numbers / parse_points: same values (bit for bit: strtod and Python's float both
round a decimal correctly, on every CPU), same rejections, same messages; and Python-style
formatting of numbers and strings for messages."""

import ctypes
import math
import shutil
import struct
import subprocess

import pytest

from cobotfmi.core.errors import CobotValueError
from cobotfmi.core.parameters import parse_numbers, parse_points
from native_paths_build import compile_library, declare


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    library, _ = compile_library(tmp_path_factory.mktemp("native_parse"))
    return declare(library)


def _native_numbers(lib, text, what="table_times"):
    values = ctypes.POINTER(ctypes.c_double)()
    count = ctypes.c_size_t()
    message = ctypes.create_string_buffer(2048)
    status = lib.cobot_parse_numbers(text.encode(), what.encode(), ctypes.byref(values),
                                     ctypes.byref(count), message, 2048)
    result = [values[k] for k in range(count.value)]
    ctypes.CDLL(None).free(values)
    return status, result, message.value.decode()


def _native_points(lib, text, dimension, what="path_waypoints"):
    values = ctypes.POINTER(ctypes.c_double)()
    count = ctypes.c_size_t()
    message = ctypes.create_string_buffer(2048)
    status = lib.cobot_parse_points(text.encode(), dimension, what.encode(), ctypes.byref(values),
                                    ctypes.byref(count), message, 2048)
    result = [[values[k * dimension + j] for j in range(dimension)] for k in range(count.value)]
    ctypes.CDLL(None).free(values)
    return status, result, message.value.decode()


def _bits(values):
    return [struct.pack("<d", v) for v in values]


ACCEPTED = [
    "0, 3, 6", "0 3 6", "0,3,6", " 1 ", "", "   ", ",", ",,, ,", "1,,2", "-1.5e-3 +2E+4 .5 5. 1.e5",
    "1_000 1_0.2_5 1e1_0", "0.1 0.2 0.30000000000000004", "1e308 1e309 -1e400 1e-320 1e-400",
    "inf -inf +Infinity INF nan -NaN", "0 -0 +0.0 -0.0", "\t1\n2\r3\x0b4\x0c5\x1c6", "1\u00a02\u20033\u30004",
    "123456789012345678901234567890 0.000000000000000000000000000001",
    "2.2250738585072011e-308 4.9406564584124654e-324 1.7976931348623157e308",
    "9007199254740993 0.1e1 00012 1e0000000000000000000000000012",
    "3.14159265358979323846264338327950288419716939937510582097494459",
    "1" + "0" * 400 + "e-400",
]

REJECTED = [
    "a", "1 x", "1;2", "0x10", "1e", "e5", ".", "+", "-", "+-1", "1__0", "_1", "1_", "1_.5", "1._5",
    "1_e5", "1e_5", "1e+_5", "infinit", "infinityy", "in_f", "nan1", "1.2.3", "1e5.5", "1 2 three",
    "1,2;3", "'1'", "1\\n2", "1e5e5", "0b101", "1j",
]


@pytest.mark.parametrize("text", ACCEPTED, ids=repr)
def test_numbers_accepted_as_python_reads_them(lib, text):
    expected = parse_numbers(text, "table_times")
    status, values, message = _native_numbers(lib, text)
    assert status == 0, message
    assert len(values) == len(expected)
    finite = [v for v in expected if not math.isnan(v)]
    assert _bits([v for v in values if not math.isnan(v)]) == _bits(finite)
    assert [math.isnan(v) for v in values] == [math.isnan(v) for v in expected]


@pytest.mark.parametrize("text", REJECTED, ids=repr)
def test_numbers_rejected_with_python_message(lib, text):
    with pytest.raises(CobotValueError) as raised:
        parse_numbers(text, "table_speeds")
    status, values, message = _native_numbers(lib, text, "table_speeds")
    assert status == 1 and values == []
    assert message == str(raised.value)


def test_non_ascii_digits_are_rejected(lib):
    """The one documented difference (cobot_parse.h): Python's float() reads fullwidth
    and other Unicode decimal digits; the native parser rejects them, with the message
    Python gives for any malformed list."""
    assert parse_numbers("\uff11", "speed") == [1.0]
    status, values, message = _native_numbers(lib, "\uff11", "speed")
    assert status == 1 and values == []
    assert message == "speed must be numbers separated by spaces or commas, got '\uff11'"


POINTS = [("2 0; 1 1.5; -1 1.5", 2), ("2 0; 1 1.5; -1 1.5;", 2), (";;2,0;;1 1.5 ;  ; ", 2),
          ("", 2), ("  ;  ", 2), ("0 0 0; 1 2 3", 3), ("1;2;3", 1), ("1_0 2e1\u00a0; 3 4", 2)]

BAD_POINTS = [("2 0; 1", 2), ("1 2 3; 4 5; 6", 2), ("1 2; , ; 3 4", 2), ("1 2; x y", 2),
              ("1 2 3", 2), ("1 2; 3 4; 5 6 7; 8", 2), ("a; 1 2 3", 2), ("1 2; 3 4 5; b", 2)]


@pytest.mark.parametrize("text, dimension", POINTS, ids=repr)
def test_points_accepted(lib, text, dimension):
    expected = parse_points(text, dimension, "path_waypoints")
    status, points, message = _native_points(lib, text, dimension)
    assert status == 0, message
    assert points == expected


@pytest.mark.parametrize("text, dimension", BAD_POINTS, ids=repr)
def test_points_rejected_with_python_message(lib, text, dimension):
    with pytest.raises(CobotValueError) as raised:
        parse_points(text, dimension, "path_waypoints")
    status, points, message = _native_points(lib, text, dimension)
    assert status == 1 and points == []
    assert message == str(raised.value)


def _comma_locale(tmp_path, monkeypatch):
    """Switch LC_NUMERIC to a locale whose decimal point is ','; compile one with
    localedef into tmp_path (LOCPATH) when none is installed."""
    import locale
    names = ("de_DE.UTF-8", "de_DE.utf8", "fr_FR.UTF-8", "nl_NL.UTF-8", "ru_RU.UTF-8")
    for attempt in range(2):
        for name in names:
            try:
                locale.setlocale(locale.LC_NUMERIC, name)
            except locale.Error:
                continue
            if locale.localeconv()["decimal_point"] == ",":
                return
        if attempt == 0 and shutil.which("localedef"):
            subprocess.run(["localedef", "-i", "de_DE", "-f", "UTF-8", str(tmp_path / "de_DE.UTF-8")],
                           capture_output=True, check=False)
            monkeypatch.setenv("LOCPATH", str(tmp_path))
    pytest.skip("no locale with a ',' decimal point is installed, and localedef could not make one")


def test_parsing_does_not_depend_on_the_c_locale(lib, tmp_path, monkeypatch):
    """With a locale whose decimal point is ',' a plain strtod would stop at '.'."""
    import locale
    previous = locale.setlocale(locale.LC_NUMERIC)
    try:
        _comma_locale(tmp_path, monkeypatch)
        status, values, _ = _native_numbers(lib, "1.5 2.25e-1")
        assert status == 0 and values == [1.5, 0.225]
        buffer = ctypes.create_string_buffer(64)
        lib.cobot_format_double(buffer, 64, 0.1)
        assert buffer.value == b"0.1"
    finally:
        locale.setlocale(locale.LC_NUMERIC, previous)


FLOATS = [0.0, -0.0, 1.0, -1.5, 0.1, 1 / 3, 2 / 3, 1e16, 1e15, 123456789012345.6, 1234567890123456.0,
          1e-4, 1e-5, 0.00012345, 1.5e-7, 5e-324, 2.2250738585072014e-308, 1.7976931348623157e308,
          1e22, 1e23, 9007199254740993.0, 100.0, 12345.678, math.pi, -math.e, math.inf, -math.inf,
          math.nan, 4.35, 0.3, 2.675, 1e300 * 1e8 / 1e8]


@pytest.mark.parametrize("x", FLOATS, ids=repr)
def test_format_double_is_python_repr(lib, x):
    buffer = ctypes.create_string_buffer(64)
    length = lib.cobot_format_double(buffer, 64, x)
    assert buffer.value.decode() == repr(x)
    assert length == len(repr(x))


def test_format_double_truncates_and_reports_the_length(lib):
    buffer = ctypes.create_string_buffer(b"#" * 8)
    assert lib.cobot_format_double(buffer, 4, 1 / 3) == len(repr(1 / 3))
    assert buffer.raw[:4] == b"0.3\0" and buffer.raw[4:8] == b"####"


@pytest.mark.parametrize("text", ["circle", "it's", 'say "hi"', "both ' and \"", "tab\there", "a\\b",
                                  "\x01\x7f", "line\nbreak", "caf\u00e9", "nb\u00a0sp", ""], ids=repr)
def test_repr_string_is_python_repr(lib, text):
    buffer = ctypes.create_string_buffer(256)
    lib.cobot_repr_string(buffer, 256, text.encode())
    assert buffer.value.decode() == repr(text)
