"""Fixtures of the native-FMU tests: one native build of every FMU per test session.

``native_models`` holds ``Operator.fmu`` and the Cobot and Controller FMUs of every
built-in architecture and of the example cart, built with
:func:`cobotfmi.native.build_native_all` into a session tmp dir. The pythonfmu FMUs
of the same session are tests/conftest.py's ``models``.
"""

import shutil

import pytest

from native_fmi_support import load_cart


@pytest.fixture(scope="session")
def native_models(tmp_path_factory):
    """Every native FMU of the project and of the example cart, built once per session."""
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler: the native FMUs cannot be built")
    from cobotfmi.cobots import ARCHITECTURES
    from cobotfmi.native import build_native_all
    directory = tmp_path_factory.mktemp("native_models")
    build_native_all(directory, list(ARCHITECTURES.values()) + [load_cart()[0]], progress=None)
    return directory

