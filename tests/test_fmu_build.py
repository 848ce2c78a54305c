"""When the FMUs are stale: any source that goes into an FMU newer than the FMU.

The checks run on a copy of the source tree in a temporary directory, with empty
stand-ins for the FMUs: staleness is a matter of files and times only.
"""

import os
import shutil
from pathlib import Path

import pytest

from cobotfmi.architecture import load_architecture
from cobotfmi.cobots import JIB
from cobotfmi.fmi import build

from conftest import EXAMPLES

SOURCES = ["architecture.py", "cobots/jib.py", "cobots/scooter.py", "core/paths.py",
           "core/parameters.py", "fmi/slavebase/slave.py", "fmi/slavebase/units.py",
           "fmi/controller_slave.py",
           "fmi/plant_slave.py", "fmi/instantiate_guard.c", "fmi/build.py", "fmi/packaging.py"]
OLD, BUILT, NEW = 1_000_000_000, 1_000_000_100, 1_000_000_200


@pytest.fixture
def tree(tmp_path):
    """(source tree copy with every file dated OLD, models directory with JIB's FMUs and
    the Operator's dated BUILT)."""
    package = tmp_path / "cobotfmi"
    shutil.copytree(build.PACKAGE, package, ignore=shutil.ignore_patterns("__pycache__"))
    for path in package.rglob("*"):
        os.utime(path, (OLD, OLD))
    models = tmp_path / "models"
    models.mkdir()
    for name in (*build.fmu_names(JIB), "Operator.fmu"):
        (models / name).write_bytes(b"")
        os.utime(models / name, (BUILT, BUILT))
    return package, models


def _date_declaring_files(architecture, when):
    for path in build.declaring_files(architecture):
        os.utime(path, (when, when))


def test_fmus_newer_than_every_source_are_fresh(tree, monkeypatch):
    package, models = tree
    monkeypatch.setattr(build, "declaring_files", lambda architecture: [])
    assert build.stale_architectures([JIB], models, package) == []


@pytest.mark.parametrize("source", SOURCES, ids=SOURCES)
def test_a_newer_source_makes_the_fmus_stale(tree, monkeypatch, source):
    package, models = tree
    monkeypatch.setattr(build, "declaring_files", lambda architecture: [])
    os.utime(package / source, (NEW, NEW))
    assert build.stale_architectures([JIB], models, package) == [JIB]


def test_a_modified_source_makes_the_fmus_stale(tree, monkeypatch):
    package, models = tree
    monkeypatch.setattr(build, "declaring_files", lambda architecture: [])
    guard = package / "fmi" / "instantiate_guard.c"
    guard.write_text(guard.read_text() + "\n/* changed */\n")  # dated now, after BUILT
    assert build.stale_architectures([JIB], models, package) == [JIB]


@pytest.mark.parametrize("name", [*build.fmu_names(JIB), "Operator.fmu"])
def test_a_missing_fmu_is_stale(tree, monkeypatch, name):
    package, models = tree
    monkeypatch.setattr(build, "declaring_files", lambda architecture: [])
    (models / name).unlink()
    assert build.stale_architectures([JIB], models, package) == [JIB]


def test_the_declaring_file_of_a_users_architecture_counts(tree, tmp_path):
    package, models = tree
    declaration = tmp_path / "my_cart.py"
    shutil.copyfile(EXAMPLES / "two_wheel_cart.py", declaration)
    cart, _ = load_architecture(declaration)
    assert declaration in build.declaring_files(cart)
    for name in build.fmu_names(cart):
        (models / name).write_bytes(b"")
        os.utime(models / name, (BUILT, BUILT))
    _date_declaring_files(cart, OLD)
    assert build.stale_architectures([cart], models, package) == []
    os.utime(declaration, (NEW, NEW))
    assert build.stale_architectures([cart], models, package) == [cart]


def test_a_file_that_imports_a_built_in_cobot_is_not_its_source(tmp_path):
    """A user's FILE.py that reaches the jib by import (its own scenarios on a built-in
    cobot) is not a source of the jib's FMUs, so a newer or a second such file leaves
    them fresh. Before, every loaded module that held the jib counted, and each new
    such file rebuilt them."""
    for name in ("mine.py", "other.py"):
        file = tmp_path / name
        file.write_text("from cobotfmi.cobots import JIB as ARCHITECTURE\nSCENARIOS = {}\n")
        architecture, _ = load_architecture(file)
        assert architecture is JIB
        assert build.declaring_files(JIB) == [build.PACKAGE / "cobots" / "jib.py"]
        assert file not in build.fmu_sources(JIB)


def test_the_built_in_declarations_are_found():
    assert Path(build.PACKAGE / "cobots" / "jib.py") in build.declaring_files(JIB)


def test_ensure_fmus_builds_the_stale_architectures_once(tree, monkeypatch):
    package, models = tree
    monkeypatch.setattr(build, "declaring_files", lambda architecture: [])
    calls = []
    monkeypatch.setattr(build, "build_all", lambda out, archs, progress: calls.append(list(archs)))
    assert build.ensure_fmus([JIB, JIB], models, package=package) == []
    assert calls == []
    os.utime(package / "core" / "loop.py", (NEW, NEW))
    assert build.ensure_fmus([JIB, JIB], models, package=package) == [JIB]
    assert calls == [[JIB]]
