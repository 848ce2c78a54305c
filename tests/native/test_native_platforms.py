"""The native FMUs for every platform: ``cobot-fmi build --backend native --platforms all``.

* The CLI builds the 7 built-in FMUs and the example cart's two (``--architecture``),
  each with binaries/linux64, win64, darwin64 and aarch64-linux; fmpy validates them.
* Every binary exports exactly the functions the host build exports (all ``fmi2*``):
  ELF with nm (x86_64) and lief (aarch64), the DLL's export table with pefile, both
  slices' export tries of the universal dylib with lief (where zig's linker adds its
  two header symbols).
* The linux64 and aarch64-linux binaries need glibc <= 2.17 (the highest ``GLIBC_``
  version of their symbols) and libc/libm only; the DLL imports KERNEL32 and the UCRT
  only; the dylib is x86_64 + arm64, links libSystem only, macOS >= 11, and its arm64
  slice is code-signed. darwin64 and aarch64-linux cannot run on this machine: those
  checks are all there is for them.
* Through the project's master the cross-built linux64 binaries give the host build's
  results bit for bit; a win64 build of tests/c_host/host.c runs jib-line and
  scooter-helix on the win64 DLLs under wine and agrees with the same host's linux64
  run to 1e-12.
* The C compiles without a warning as pedantic C99 (no VLA, no GNU extension) with gcc
  and zig cc, for Linux and Windows; ``restrict`` only behind COBOT_RESTRICT.
* docs/native.md's compile commands are the ones generated from ROLE_SOURCES (the list
  SourceFiles is written from), and each FMU compiled from its documented command alone
  loads and runs.

The cross-built FMUs are built once per session; zig keeps its caches in the user's
cache directory (cobotfmi.native.cross.zig_cache_directory), so only a machine's first
run pays for building each target's C library.
"""

import importlib.util
import os
import re
import shlex
import shutil
import subprocess
import time
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu

from cobotfmi.native import build as native_build
from cobotfmi.native import cross
from native_fmi_support import native_models  # noqa: F401  (session fixture)
from native_fmi_support import CART_FILE, NATIVE_FMUS, ROOT

BUILT_IN = [n for n in NATIVE_FMUS if not n.startswith("TwoWheelCart")]
FOLDERS = ("linux64", "win64", "darwin64", "aarch64-linux")
HOST_SOURCE = ROOT / "tests" / "c_host" / "host.c"
FMI_HEADERS = Path(fmpy.__file__).parent / "c-code"
NATIVE_DOC = ROOT / "docs" / "native.md"
WINE_SCENARIOS = ("jib-line", "scooter-helix")
WINE_AGREEMENT = 1e-12
HAVE_ZIG = importlib.util.find_spec("ziglang") is not None
needs_zig = pytest.mark.skipif(not HAVE_ZIG, reason="ziglang not installed (pip install -e '.[test]')")

_CROSS = {}


@pytest.fixture(scope="session")
def cross_models(tmp_path_factory):
    """(directory, build seconds) of ``cobot-fmi build --backend native --platforms all``
    with the example cart, run once per session."""
    if not HAVE_ZIG:
        pytest.skip("ziglang not installed (pip install -e '.[test]')")
    key = str(tmp_path_factory.getbasetemp())
    if key not in _CROSS:
        from cobotfmi.cli import main
        directory = tmp_path_factory.mktemp("native_all_platforms")
        start = time.perf_counter()
        status = main(["build", "--backend", "native", "--platforms", "all", "--out", str(directory),
                       "--architecture", str(CART_FILE)])
        assert status == 0
        _CROSS[key] = (directory, time.perf_counter() - start)
    return _CROSS[key]


@pytest.fixture(scope="session")
def unzipped(cross_models, tmp_path_factory):
    """FMU name -> its extracted directory."""
    base = tmp_path_factory.mktemp("native_all_unzipped")
    return {name: Path(fmpy.extract(str(cross_models[0] / name), str(base / name[:-4])))
            for name in NATIVE_FMUS}


def binary(unzipped, name, folder):
    extension = cross.PLATFORMS[folder].extension
    return unzipped[name] / "binaries" / folder / f"{name[:-4]}{extension}"


def host_exports(native_models, name, tmp_path):
    """The dynamic symbols the host (gcc) build defines: the reference set."""
    directory = Path(fmpy.extract(str(native_models / name), str(tmp_path / "host")))
    library = directory / "binaries" / "linux64" / f"{name[:-4]}.so"
    output = subprocess.run(["nm", "-D", "--defined-only", str(library)], capture_output=True,
                            text=True, check=True).stdout
    return {line.split()[-1] for line in output.splitlines() if line.split()[1] in "TDBR"}


# -- the files ------------------------------------------------------------------------------


def test_all_builds_every_fmu_with_the_four_platform_folders(cross_models):
    directory, seconds = cross_models
    print(f"--platforms all, 9 FMUs: {seconds:.1f} s")
    assert sorted(p.name for p in directory.glob("*.fmu")) == sorted(NATIVE_FMUS)
    for name in NATIVE_FMUS:
        with zipfile.ZipFile(directory / name) as archive:
            binaries = sorted(n for n in archive.namelist() if n.startswith("binaries/"))
        identifier = name[:-4]
        assert binaries == sorted(f"binaries/{f}/{identifier}{cross.PLATFORMS[f].extension}"
                                  for f in FOLDERS), binaries


@pytest.mark.parametrize("name", NATIVE_FMUS)
def test_fmpy_validation_finds_no_problem(cross_models, name):
    assert validate_fmu(str(cross_models[0] / name)) == []


def glibc_versions(library):
    """The GLIBC_x.y versions the library's dynamic symbols need (objdump -T)."""
    output = subprocess.run(["objdump", "-T", str(library)], capture_output=True, text=True,
                            check=True).stdout
    return {tuple(int(x) for x in v.split(".")) for v in re.findall(r"GLIBC_(\d+(?:\.\d+)+)", output)}


@pytest.mark.parametrize("name", NATIVE_FMUS)
def test_linux64_binary_needs_glibc_2_17_at_most_and_only_libc_and_libm(unzipped, name):
    library = binary(unzipped, name, "linux64")
    versions = glibc_versions(library)
    assert versions and max(versions) <= (2, 17), f"{library.name} needs GLIBC_{max(versions)}"
    output = subprocess.run(["objdump", "-p", str(library)], capture_output=True, text=True,
                            check=True).stdout
    needed = set(re.findall(r"NEEDED\s+(\S+)", output))   # libm only where a function uses it
    assert "libc.so.6" in needed and needed <= {"libc.so.6", "libm.so.6"}, needed


@pytest.mark.parametrize("name", NATIVE_FMUS)
def test_linux64_binary_exports_what_the_host_build_exports(unzipped, native_models, name, tmp_path):
    output = subprocess.run(["nm", "-D", "--defined-only", str(binary(unzipped, name, "linux64"))],
                            capture_output=True, text=True, check=True).stdout
    exported = {line.split()[-1] for line in output.splitlines() if line.split()[1] in "TDBR"}
    expected = host_exports(native_models, name, tmp_path)
    assert all(symbol.startswith("fmi2") for symbol in expected) and "fmi2DoStep" in expected
    assert exported == expected


@pytest.mark.parametrize("name", NATIVE_FMUS)
def test_aarch64_linux_binary_is_arm64_needs_glibc_2_17_and_exports_fmi2_only(unzipped, native_models,
                                                                              name, tmp_path):
    lief = pytest.importorskip("lief")
    library = lief.ELF.parse(str(binary(unzipped, name, "aarch64-linux")))
    assert library.header.machine_type == lief.ELF.ARCH.AARCH64
    versions = {tuple(int(x) for x in aux.name[len("GLIBC_"):].split("."))
                for requirement in library.symbols_version_requirement
                for aux in requirement.get_auxiliary_symbols() if aux.name.startswith("GLIBC_")}
    assert versions and max(versions) <= (2, 17), versions
    assert "libc.so.6" in library.libraries and set(library.libraries) <= {"libc.so.6", "libm.so.6"}
    exported = {s.name for s in library.exported_symbols}
    assert exported == host_exports(native_models, name, tmp_path)


@pytest.mark.parametrize("name", NATIVE_FMUS)
def test_win64_dll_exports_what_the_host_build_exports_and_imports_only_the_c_runtime(
        unzipped, native_models, name, tmp_path):
    pefile = pytest.importorskip("pefile")
    dll = pefile.PE(str(binary(unzipped, name, "win64")))
    assert dll.FILE_HEADER.Machine == pefile.MACHINE_TYPE["IMAGE_FILE_MACHINE_AMD64"]
    assert dll.is_dll()
    exported = {e.name.decode() for e in dll.DIRECTORY_ENTRY_EXPORT.symbols}
    assert exported == host_exports(native_models, name, tmp_path)
    imported = {entry.dll.decode().lower() for entry in dll.DIRECTORY_ENTRY_IMPORT}
    assert all(d == "kernel32.dll" or d.startswith("api-ms-win-crt-") for d in imported), imported


#: What zig's Mach-O linker exports besides the code: the image's header and DSO handle,
#: symbols the linker defines (Apple's ld makes them private; zig has no option to).
MACHO_LINKER_SYMBOLS = {"__mh_dylib_header", "___dso_handle"}


def macho_exports(macho):
    """The names in a Mach-O file's export trie (what dyld resolves)."""
    trie = macho.dyld_info if macho.has_dyld_info else macho.dyld_exports_trie
    return {export.symbol.name for export in trie.exports}


@pytest.mark.parametrize("name", NATIVE_FMUS)
def test_darwin64_dylib_is_universal_and_exports_the_fmi2_functions(unzipped, native_models, name,
                                                                     tmp_path):
    """Checked, not run: no macOS here. Both slices: a dylib named @rpath/<id>.dylib that
    loads libSystem only, for macOS >= 11, exporting the host build's fmi2 functions
    (Mach-O names start with '_') and the two linker symbols; arm64 code-signed."""
    lief = pytest.importorskip("lief")
    lief.logging.disable()   # its parser reports an empty optional table as an error
    commands = lief.MachO.LoadCommand.TYPE
    fat = lief.MachO.parse(str(binary(unzipped, name, "darwin64")))
    assert fat is not None and fat.size == 2
    slices = {str(fat.at(i).header.cpu_type).split(".")[-1]: fat.at(i) for i in range(fat.size)}
    assert sorted(slices) == ["ARM64", "X86_64"]
    expected = {"_" + s for s in host_exports(native_models, name, tmp_path)}
    for architecture, macho in slices.items():
        assert macho.header.file_type == lief.MachO.Header.FILE_TYPE.DYLIB
        assert [c.name for c in macho.commands if c.command == commands.ID_DYLIB] == [
            f"@rpath/{name[:-4]}.dylib"]
        assert [c.name for c in macho.commands if c.command == commands.LOAD_DYLIB] == [
            "/usr/lib/libSystem.B.dylib"], architecture
        assert macho.build_version.platform == lief.MachO.BuildVersion.PLATFORMS.MACOS
        assert list(macho.build_version.minos[:2]) == [11, 0], (architecture, macho.build_version.minos)
        assert macho_exports(macho) == expected | MACHO_LINKER_SYMBOLS, architecture
    assert slices["ARM64"].has_code_signature   # macOS kills unsigned arm64 code


# -- results through the binaries ---------------------------------------------------------


@pytest.mark.parametrize("scenario", ["jib-line", "scooter-helix", "unicycle-spline"])
def test_cross_built_linux64_binaries_give_the_host_builds_results_bit_for_bit(
        cross_models, native_models, scenario):
    from cobotfmi.cosim import simulate_fmi
    from cobotfmi.scenarios import SCENARIOS
    cross_run = simulate_fmi(SCENARIOS[scenario], cross_models[0])
    host_run = simulate_fmi(SCENARIOS[scenario], native_models)
    assert cross_run.columns == host_run.columns
    assert np.array_equal(cross_run.data, host_run.data, equal_nan=True), (
        f"max deviation {np.nanmax(np.abs(cross_run.data - host_run.data)):.3g}")


def wine_command():
    """The wine loader for 64-bit programs, or None."""
    for candidate in ("wine", "wine64", "/usr/lib/wine/wine64"):
        found = shutil.which(candidate) or (candidate if os.access(candidate, os.X_OK) else None)
        if found:
            return found
    return None


def wine_environment():
    """A persistent wine prefix under the user cache (its first creation takes a while), no
    debug output, no prompt to install Mono or Gecko."""
    environment = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "LD_PRELOAD", "PYTHONPATH")}
    prefix = cross.zig_cache_directory().parent / "wine"
    prefix.mkdir(parents=True, exist_ok=True)
    environment.update(WINEPREFIX=str(prefix), WINEDEBUG="-all", WINEDLLOVERRIDES="mscoree,mshtml=")
    return environment


@pytest.fixture(scope="module")
def hosts(tmp_path_factory):
    """(linux host, win64 host.exe): tests/c_host/host.c built with gcc and with zig cc."""
    compiler = shutil.which("gcc") or shutil.which("cc")
    if compiler is None:
        pytest.skip("no C compiler (gcc)")
    directory = tmp_path_factory.mktemp("c_hosts")
    linux, windows = directory / "host", directory / "host.exe"
    flags = ["-std=c99", "-O2", "-Wall", "-Wextra", f"-I{FMI_HEADERS}"]
    process = subprocess.run([compiler, *flags, "-o", str(linux), str(HOST_SOURCE), "-ldl"],
                             capture_output=True, text=True)
    assert process.returncode == 0 and not process.stderr.strip(), process.stderr
    process = cross.zig_cc("x86_64-windows-gnu", [*flags, "-o", str(windows), str(HOST_SOURCE)])
    assert process.returncode == 0 and not process.stderr.strip(), process.stderr
    return linux, windows


def run_host_on(scenario, executable, models, work, wine=None):
    """Run the C host on ``scenario`` with the FMUs in ``models``; its CSV as an array."""
    from test_c_host import host_configuration
    from cobotfmi.cosim import scenario_system
    from cobotfmi.scenarios import SCENARIOS
    work.mkdir(parents=True)
    description = scenario_system(SCENARIOS[scenario], 0.001, None, models)
    text = host_configuration(description, work)
    environment = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH")}
    command = [str(executable), str(work / "host.cfg")]
    if wine:   # the Windows program sees the machine's / as drive Z:
        text = text.replace(str(work), f"Z:{work}")
        environment = wine_environment()
        command = [wine, str(executable), f"Z:{work / 'host.cfg'}"]
    (work / "host.cfg").write_text(text)
    process = subprocess.run(command, capture_output=True, text=True, cwd=work, env=environment,
                             timeout=900)
    assert process.returncode == 0, f"{command[0]} ended with {process.returncode}:\n{process.stderr[-3000:]}"
    with open(work / "host.csv") as handle:
        header = handle.readline().strip().split(",")
    return header, np.loadtxt(work / "host.csv", delimiter=",", skiprows=1, ndmin=2)


@pytest.mark.parametrize("scenario", WINE_SCENARIOS)
def test_win64_dlls_under_wine_agree_with_the_linux64_run_to_1e_12(cross_models, hosts, scenario,
                                                                    tmp_path):
    """The same host program, once for Linux on the linux64 binaries and once for Windows
    on the win64 DLLs (under wine): every recorded column at every recorded step."""
    wine = wine_command()
    if wine is None:
        pytest.skip("no wine64 on this machine (.ci/run installs it with apt-get)")
    linux_header, linux = run_host_on(scenario, hosts[0], cross_models[0], tmp_path / "linux")
    windows_header, windows = run_host_on(scenario, hosts[1], cross_models[0], tmp_path / "wine", wine)
    assert windows_header == linux_header
    assert windows.shape == linux.shape and linux.shape[0] > 100
    deviation = np.abs(windows - linux).max(axis=0)
    worst = int(np.argmax(deviation))
    print(f"{scenario}: wine vs linux64, {linux.shape[0]} rows x {linux.shape[1]} columns, max "
          f"|difference| {deviation.max():.3g} ({linux_header[worst]}), columns equal to the bit: "
          f"{int(np.sum(deviation == 0))}")
    assert deviation.max() <= WINE_AGREEMENT, f"{linux_header[worst]}: {deviation.max():.3g}"


# -- sources any C99 compiler takes ---------------------------------------------------------


@pytest.fixture(scope="module")
def staged_sources(tmp_path_factory):
    """role -> (sources directory, .c files) of the Operator and the Scooter's and the
    cart's Cobot and Controller (the richest generated maps)."""
    from cobotfmi.cobots import ARCHITECTURES
    from cobotfmi.native import model_description as md
    from native_fmi_support import load_cart
    staged = {}
    cart = load_cart()[0]
    for role, architecture in (("operator", None), ("cobot", ARCHITECTURES["Scooter"]),
                               ("controller", ARCHITECTURES["Scooter"]), ("cobot", cart),
                               ("controller", cart)):
        key = md.model_identifier(role, architecture)
        directory = tmp_path_factory.mktemp(key)
        # the description the build compiles against (native/build.py, _prepare)
        variables = md.variables_of(md.with_model_exchange(md.pythonfmu_description(role, architecture),
                                                           role, architecture))
        staged[key] = (directory, native_build.stage_sources(directory, role, architecture,
                                                             variables=variables))
    return staged


STRICT = ["-std=c99", "-pedantic-errors", "-Wall", "-Wextra", "-Wvla", "-Werror"]
COMPILERS = {"gcc": None, "zig cc linux": "x86_64-linux-gnu.2.17", "zig cc windows": "x86_64-windows-gnu",
             "zig cc macos": "aarch64-macos.11.0"}


@pytest.mark.parametrize("compiler", COMPILERS)
def test_sources_compile_as_strict_c99_without_a_warning(staged_sources, compiler, tmp_path):
    """gcc checks the syntax only; zig cc (whose -fsyntax-only fails on its own cache) links
    the library, from the sources' copy in its cache so that a second run is quick."""
    target = COMPILERS[compiler]
    for key, (directory, files) in staged_sources.items():
        if target is None:
            gcc = shutil.which("gcc")
            if gcc is None:
                pytest.skip("no gcc")
            process = subprocess.run([gcc, *STRICT, "-fsyntax-only", f"-I{directory}",
                                      *[str(directory / f) for f in files]], capture_output=True, text=True)
        else:
            if not HAVE_ZIG:
                pytest.skip("ziglang not installed")
            stable = cross.stable_sources(directory, files)
            position = ["-fPIC"] if "windows" not in target else []
            process = cross.zig_cc(target, [*STRICT, *position, "-shared", f"-I{stable}", "-o",
                                            str(tmp_path / f"{key}.lib"), *[str(stable / f) for f in files],
                                            "-lm"])
        assert process.returncode == 0 and process.stderr == "", f"{key}:\n{process.stderr[-3000:]}"


def test_restrict_appears_only_behind_the_cobot_restrict_macro(staged_sources):
    """MSVC's C mode takes neither ``restrict`` (it needs /std:c11) nor VLAs (-Wvla above)."""
    for directory, _ in staged_sources.values():
        for path in sorted(directory.iterdir()):
            if path.suffix not in (".c", ".h") or path.name.startswith("fmi2"):
                continue
            code = re.sub(r"/\*.*?\*/", "", path.read_text(), flags=re.S)
            lines = [line for line in code.splitlines() if re.search(r"\brestrict\b", line)]
            assert lines == ["#define COBOT_RESTRICT restrict"] * (path.name == "cobot_arch.h"), (
                path.name, lines)


# -- the documented commands -------------------------------------------------------------------


def documented_block():
    text = NATIVE_DOC.read_text()
    begin, end = "<!-- compile commands: generated -->", "<!-- end of the generated compile commands -->"
    assert begin in text and end in text, f"{NATIVE_DOC.name} lacks the generated block's markers"
    return text.split(begin, 1)[1].split(end, 1)[0].strip() + "\n"


def test_docs_compile_commands_are_the_generated_ones():
    """Regenerate with ``python -m cobotfmi.native.build --print-compile-commands``."""
    assert documented_block() == native_build.documented_compile_commands()


@pytest.mark.parametrize("name", BUILT_IN)
def test_each_fmu_compiled_from_its_documented_command_alone_loads_and_runs(native_models, name,
                                                                            tmp_path):
    """The Linux line of docs/native.md for the FMU's role (its identifier put in), run in
    the unzipped sources/; the FMU with that library instead of the shipped one runs."""
    from fmpy import simulate_fmu
    identifier = name[:-4]
    role = ("operator" if identifier == "Operator" else "cobot" if identifier.endswith("Cobot")
            else "controller")
    example = {"operator": "Operator", "cobot": "JibCobot", "controller": "JibController"}[role]
    lines = documented_block().splitlines()
    start = lines.index(next(l for l in lines if l.startswith(f"# {example};")))
    command = next(l for l in lines[start:] if l.startswith("cc "))
    directory = Path(fmpy.extract(str(native_models / name), str(tmp_path / identifier)))
    library = directory / "binaries" / "linux64" / f"{identifier}.so"
    library.unlink()
    compiler = shutil.which("cc") or shutil.which("gcc")
    arguments = shlex.split(command.replace(example, identifier))[1:]
    process = subprocess.run([compiler, *arguments], cwd=directory / "sources", capture_output=True,
                             text=True)
    assert process.returncode == 0 and process.stderr == "", process.stderr[-3000:]
    (directory / "sources" / library.name).rename(library)
    result = simulate_fmu(str(directory), stop_time=0.05, step_size=0.001, output_interval=0.001)
    assert len(result) == 51


# -- the options -------------------------------------------------------------------------------


def test_platforms_option_words():
    assert cross.parse_platforms("host") == [(cross.host_platform(), False)]
    assert cross.parse_platforms("all") == [(f, True) for f in FOLDERS]
    assert cross.parse_platforms("host,win64") == [(cross.host_platform(), False), ("win64", True)]
    for bad, said in (("win32", "unknown platform 'win32'"), ("win64,win64", "names win64 twice"),
                      ("all,linux64", "unknown platform 'all'")):
        with pytest.raises(cross.CrossBuildError, match=said):
            cross.parse_platforms(bad)


def test_a_missing_zig_is_one_line_naming_the_extra(monkeypatch, tmp_path, capsys):
    from cobotfmi.cli import main
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "ziglang" else real(name, *a))
    assert main(["build", "--backend", "native", "--platforms", "host,win64", "--out", str(tmp_path)]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "cobotfmi[cross]" in error and "ziglang" in error, error
    assert not list(tmp_path.iterdir())
