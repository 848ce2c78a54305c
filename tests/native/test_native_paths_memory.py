"""Memory safety of native-paths' runtime files (cobot_paths, cobot_parse,
cobot_operator, model_operator): the harness driver, which runs every function on valid
and invalid input, under valgrind memcheck with no leak and no invalid access."""

import shutil
import subprocess

import pytest

from native_paths_build import compile_driver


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
