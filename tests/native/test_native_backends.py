"""A models directory holds FMUs of one backend; building for a run never replaces the
other backend's FMUs, and the library builds in the backend the directory holds."""

import shutil
import subprocess
import sys
import zipfile

import pytest

from cobotfmi import backends
from cobotfmi.cobots import JIB
from cobotfmi.ssp import export_ssp
from native_fmi_support import native_models  # noqa: F401  (session fixture)

JIB_FMUS = ("Operator.fmu", "JibCobot.fmu", "JibController.fmu")


def copy_fmus(source, target):
    target.mkdir()
    for name in JIB_FMUS:
        shutil.copy2(source / name, target / name)
    return target


def test_each_fmu_knows_its_backend(models, native_models):
    assert {backends.fmu_backend(models / n) for n in JIB_FMUS} == {"pythonfmu"}
    assert {backends.fmu_backend(native_models / n) for n in JIB_FMUS} == {"native"}
    assert backends.fmu_backend(models / "missing.fmu") is None


@pytest.mark.parametrize("held, asked", [("native", "pythonfmu"), ("pythonfmu", "native")])
def test_a_build_of_one_backend_never_replaces_the_other(models, native_models, tmp_path, held, asked):
    directory = copy_fmus(native_models if held == "native" else models, tmp_path / "fmus")
    before = {n: (directory / n).read_bytes() for n in JIB_FMUS}
    command = [sys.executable, "-m", "cobotfmi.cli", "run", "jib-line", "--models", str(directory),
               "--out", str(tmp_path / "out"), "--no-figures", "--quiet", "--backend", asked]
    process = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert process.returncode == 2
    assert f"holds {held} FMUs" in process.stderr and "Traceback" not in process.stderr
    assert {n: (directory / n).read_bytes() for n in JIB_FMUS} == before


def test_ssp_export_uses_the_backend_the_directory_holds(native_models, tmp_path):
    directory = copy_fmus(native_models, tmp_path / "fmus")
    before = {n: (directory / n).read_bytes() for n in JIB_FMUS}
    archive = export_ssp("jib-line", tmp_path / "ssp", models_dir=directory)
    with zipfile.ZipFile(archive) as ssp:
        packed = {name.rsplit("/", 1)[-1]: ssp.read(name) for name in ssp.namelist()
                  if name.endswith(".fmu")}
    assert packed and all(packed[n] == before[n] for n in packed)
    assert {n: (directory / n).read_bytes() for n in JIB_FMUS} == before


def test_an_unknown_backend_is_refused(tmp_path):
    with pytest.raises(ValueError, match="backend must be one of pythonfmu, native"):
        backends.ensure_fmus([JIB], tmp_path, "python")
