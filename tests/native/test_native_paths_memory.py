"""Memory safety of native-paths' runtime files (cobot_paths, cobot_parse,
cobot_operator, model_operator): the harness driver, which runs every function on valid
and invalid input, under valgrind memcheck with no leak and no invalid access."""

import shutil
import subprocess

import pytest

from native_paths_build import compile_driver, compile_failing_alloc_driver


def test_driver_is_clean_under_valgrind(tmp_path):
    driver = compile_driver(tmp_path)
    plain = subprocess.run([str(driver)], capture_output=True, text=True, timeout=120)
    assert plain.returncode == 0, plain.stdout + plain.stderr
    assert "OK (0 failures)" in plain.stdout
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.skip("valgrind is not installed: the driver ran without memcheck only")
    result = subprocess.run(
        [valgrind, "--tool=memcheck", "--leak-check=full", "--show-leak-kinds=all",
         "--errors-for-leak-kinds=all", "--error-exitcode=97", str(driver)],
        capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-4000:]
    assert "ERROR SUMMARY: 0 errors" in result.stderr
    assert "All heap blocks were freed" in result.stderr


def test_every_allocation_failure_is_reported_and_leaks_nothing(tmp_path):
    """Allocation k fails, for k = 0, 1, ... until the scenario (paths of every type from
    parsed waypoints, number lists, the Operator model with a table) runs through: each
    failure gives a NO_MEMORY status or MODEL_ERROR with an "out of memory" message."""
    driver = compile_failing_alloc_driver(tmp_path)
    plain = subprocess.run([str(driver)], capture_output=True, text=True, timeout=120)
    assert plain.returncode == 0, plain.stdout + plain.stderr
    tried = int(plain.stdout.split(",")[1].split()[0])
    assert plain.stdout.startswith("OK (0 failures") and tried > 20
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        pytest.skip("valgrind is not installed: the driver ran without memcheck only")
    result = subprocess.run([valgrind, "--leak-check=full", "--errors-for-leak-kinds=all",
                             "--error-exitcode=97", str(driver)], capture_output=True, text=True,
                            timeout=600)
    assert result.returncode == 0, result.stderr[-4000:]
    assert "All heap blocks were freed" in result.stderr
