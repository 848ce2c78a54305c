"""Build, vendor and verify cobotfmi FMUs (build time only; never import this
module inside an FMU: it imports fmpy).

Typical use for one FMU::

    from cobotfmi.fmi.packaging import build_fmu

    fmu = build_fmu(
        "stage/cobotfmi_cvt_controller_1a2b3c.py",   # unique module name
        "models",
        packages={"cobotfmi_rt_1a2b3c": "stage/runtime"},  # vendored under that name
        documentation="CVT path-following controller ...",
    )

where the slave script imports the *vendored* name, e.g.
``from cobotfmi_rt_1a2b3c.fmi.slavebase import CobotSlave`` (what
:mod:`cobotfmi.fmi.build` generates). The script stem and every shipped package name
must be unique to the FMU's sources, and a shipped package self-contained (relative
imports only); why, and why the build runs in a subprocess: ``docs/fmi.md``.
"""

from __future__ import annotations

import ast
import html
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping, Optional, Sequence, Union

from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

PathLike = Union[str, os.PathLike]

__all__ = [
    "FmuBuildError",
    "FmuValidationError",
    "VendoringError",
    "RuntimeImportReport",
    "HEAVY_MODULES",
    "build_fmu",
    "vendor_package",
    "check_model_description",
    "probe_runtime_imports",
    "simulate_checked",
    "FmuSimulationError",
]

#: Top-level modules an FMU must not import at runtime (slow start-up; scipy
#: and python-control have made host processes abort at exit).
HEAVY_MODULES = ("scipy", "sympy", "control", "matplotlib")

_VENDOR_IGNORE = ("__pycache__", "*.pyc", "*.pyo", "*.egg-info", ".pytest_cache", ".mypy_cache")
_RESERVED_RESOURCE_NAMES = {"pythonfmu", "slavemodule.txt"}


class FmuBuildError(RuntimeError):
    """Building an FMU failed (bad arguments, or pythonfmu reported an error)."""


class FmuValidationError(FmuBuildError):
    """The built FMU does not pass validation.

    Attributes
    ----------
    problems : list of str
        One entry per problem found by ``fmpy.validation.validate_fmu`` or
        :func:`check_model_description`.
    """

    def __init__(self, fmu_name: str, problems: Sequence[str]):
        self.problems = list(problems)
        listing = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"FMU {fmu_name} failed validation ({len(self.problems)} problem(s)):\n{listing}")


class VendoringError(ValueError):
    """A package cannot be vendored under a new name."""


class FmuSimulationError(RuntimeError):
    """An FMU reported errors or stopped early during :func:`simulate_checked`.

    Attributes
    ----------
    messages : list of tuple
        ``(status, category, message)`` of every FMI log message of the run.
    result : numpy.ndarray or None
        The (truncated) result returned by ``fmpy.simulate_fmu``.
    """

    def __init__(self, text: str, messages: Sequence[tuple], result=None):
        super().__init__(text)
        self.messages = list(messages)
        self.result = result


# ---------------------------------------------------------------------------
# Vendoring
# ---------------------------------------------------------------------------


def vendor_package(
    src_package_dir: PathLike,
    new_name: str,
    dest_dir: PathLike,
    *,
    ignore: Iterable[str] = (),
    overwrite: bool = False,
) -> Path:
    """Copy a pure-Python package under a new top-level name.

    The copy can ship inside an FMU without colliding with the host's (or
    another FMU's) copy of the original package, because modules are shared
    by name in the interpreter all pythonfmu FMUs use.  The package must use
    only relative imports for its own modules, none reaching above its root:
    absolute self-imports would silently resolve to the *original* package,
    and ``from .. import x`` fails in a top-level copy; both are rejected.

    Parameters
    ----------
    src_package_dir : path-like
        Directory of the package (e.g. ``fmu_src/cobotfmi``).
    new_name : str
        New top-level name, a valid identifier not importable in the current
        environment (e.g. ``"cobotfmi_cvt_controller_rt"``).
    dest_dir : path-like
        Directory that receives ``<dest_dir>/<new_name>/``.
    ignore : iterable of str, optional
        Extra glob patterns (file or directory names) to leave out, added to
        caches and ``*.pyc``.
    overwrite : bool, optional
        Replace an existing ``<dest_dir>/<new_name>`` instead of failing.

    Returns
    -------
    pathlib.Path
        Directory of the vendored copy.  If the source has no
        ``__init__.py`` (namespace package), an empty one is created in the
        copy so that the vendored package cannot merge with other directories
        of the same name.

    Raises
    ------
    VendoringError
        If the source is not a package directory, the new name is invalid or
        importable, the target exists, or the package imports itself
        absolutely or relatively above its root.
    """
    src = Path(src_package_dir).resolve()
    _check_vendoring(src, new_name, ignore)
    dest = Path(dest_dir) / new_name
    if dest.exists():
        if not overwrite:
            raise VendoringError(f"{dest} already exists (pass overwrite=True to replace it)")
        shutil.rmtree(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    shutil.copytree(src, dest, ignore=shutil.ignore_patterns(*_VENDOR_IGNORE, *ignore))
    init = dest / "__init__.py"
    if not init.exists():
        init.write_text(f'"""Vendored copy of {src.name!r} (namespace package made regular)."""\n', encoding="utf-8")
    return dest


def _check_vendoring(src: Path, new_name: str, ignore: Iterable[str]) -> None:
    """Raise :class:`VendoringError` unless ``src`` can be copied as ``new_name``."""
    if not src.is_dir():
        raise VendoringError(f"package directory {src} does not exist or is not a directory")
    if not any(src.glob("*.py")) and not (src / "__init__.py").exists():
        raise VendoringError(f"{src} contains no Python modules; expected a package directory")
    if not isinstance(new_name, str) or not new_name.isidentifier() or "." in new_name:
        raise VendoringError(f"new package name must be a plain identifier, got {new_name!r}")
    if new_name == src.name:
        raise VendoringError(f"new name {new_name!r} equals the original package name; choose a unique name")
    existing = _importable_origin(new_name)
    if existing is not None:
        raise VendoringError(
            f"new name {new_name!r} is already importable here ({existing}); it would shadow or be "
            "shadowed by that module inside the shared FMU interpreter"
        )
    offenders = _absolute_self_imports(src, src.name, ignore)
    if offenders:
        listing = "\n".join(f"  {o}" for o in offenders)
        raise VendoringError(
            f"package {src.name!r} cannot be copied as {new_name!r}: absolute self-imports would load "
            "the original package, and relative imports above the package root would fail. "
            f"Use relative imports inside the package only:\n{listing}"
        )


def _absolute_self_imports(src: Path, package: str, ignore: Iterable[str]) -> list[str]:
    ignored = tuple(ignore)
    offenders = []
    for path in sorted(src.rglob("*.py")):
        rel = path.relative_to(src)
        if any(part == "__pycache__" for part in rel.parts):
            continue
        if ignored and any(Path(*rel.parts[: i + 1]).match(p) for p in ignored for i in range(len(rel.parts))):
            continue
        max_level = len(rel.parts)  # "a.py": 1 (the package itself); "sub/b.py": 2; deeper escapes
        try:
            tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        except SyntaxError as exc:
            raise VendoringError(f"cannot parse {path}: {exc}") from exc
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level > max_level:
                target = "." * node.level + (node.module or "")
                offenders.append(f"{rel}:{node.lineno}: relative import {target!r} leaves the package")
                continue
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                if name == package or name.startswith(package + "."):
                    offenders.append(f"{rel}:{node.lineno}: import of {name!r}")
    return offenders


def _importable_origin(name: str, ignore_dirs: Iterable[Path] = ()) -> Optional[str]:
    """Where ``name`` would be imported from here, or None (ignoring ``ignore_dirs``)."""
    if name in sys.builtin_module_names or name in getattr(sys, "stdlib_module_names", ()):
        return "the standard library"
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return None
    if spec is None:
        return None
    locations = [spec.origin] if spec.origin not in (None, "namespace") else []
    locations += list(spec.submodule_search_locations or [])
    ignored = [d.resolve() for d in ignore_dirs]
    for loc in locations:
        loc_path = Path(loc).resolve()
        if any(loc_path == d or d in loc_path.parents for d in ignored):
            continue
        if _inside_extracted_fmu(loc_path):
            continue
        return str(loc)
    return None


def _inside_extracted_fmu(path: Path) -> bool:
    """True for files of an FMU loaded into this process (``.../resources/...``).

    Loading a pythonfmu FMU leaves its ``resources`` directory on ``sys.path``
    and its modules in ``sys.modules`` (fmpy deletes the extraction directory
    afterwards); such a module is the FMU's own copy, not a collision.
    """
    for parent in path.parents:
        if parent.name == "resources":
            return (parent / "slavemodule.txt").is_file() or not parent.exists()
    return False


# ---------------------------------------------------------------------------
# Building
# ---------------------------------------------------------------------------

_BUILD_CODE = r"""
import json, sys
from pythonfmu import FmuBuilder
args = json.loads(sys.argv[1])
path = FmuBuilder.build_FMU(args["script"], dest=args["dest"], project_files=args["project_files"],
                            documentation_folder=args["documentation"], **args["options"])
print("COBOTFMI_BUILT " + json.dumps(str(path)))
"""


def build_fmu(
    slave_script: PathLike,
    dest_dir: PathLike,
    project_files: Iterable[PathLike] = (),
    documentation: Union[None, str, os.PathLike] = None,
    *,
    packages: Optional[Mapping[str, PathLike]] = None,
    fmu_options: Optional[Mapping[str, bool]] = None,
    timeout: float = 300.0,
) -> Path:
    """Build a co-simulation FMU from a pythonfmu slave script and validate it.

    Parameters
    ----------
    slave_script : path-like
        Python file defining one concrete :class:`~cobotfmi.fmi.slavebase.CobotSlave`
        subclass; its stem, the module name inside the FMU, must not name a module
        importable here.
    dest_dir : path-like
        Directory for ``<ClassName>.fmu`` (created if needed; an FMU of that name is
        replaced).
    project_files : iterable of path-like, optional
        Files or directories (unique names, caches left out) copied into
        ``resources/``, importable by the script at build time and at runtime.
    documentation : str or os.PathLike, optional
        ``str``: text (or HTML, if it starts with ``<``) for
        ``documentation/index.html``; a path: a directory with an ``index.html``.
    packages : mapping of str to path-like, optional
        ``{new_name: package_dir}`` vendored with :func:`vendor_package` into
        ``resources/<new_name>`` (importable under that name at build time too).
    fmu_options : mapping of str to bool, optional
        pythonfmu ``CoSimulation`` flags, applied after the slave's ``to_xml``.
    timeout : float, optional
        Seconds allowed for the pythonfmu subprocess.

    Returns
    -------
    pathlib.Path
        The validated FMU.

    Raises
    ------
    FmuBuildError
        An invalid argument, or pythonfmu failed (its error output is in the message).
    FmuValidationError
        fmpy's validation or :func:`check_model_description` found problems; the FMU
        is not written to ``dest_dir``.
    """
    script = Path(slave_script).resolve()
    packages = dict(packages or {})
    extra = [Path(p).resolve() for p in project_files]
    _check_build_arguments(script, extra, packages)
    with tempfile.TemporaryDirectory(prefix="cobotfmi_build_") as tmp:
        stage = Path(tmp) / "stage"
        staged_files = _stage_sources(stage, script, packages, extra)
        doc_dir = _stage_documentation(documentation, Path(tmp) / "documentation")
        out_dir = Path(tmp) / "out"
        out_dir.mkdir()
        args = {
            "script": str(stage / script.name),
            "dest": str(out_dir),
            "project_files": [str(p) for p in staged_files],
            "documentation": None if doc_dir is None else str(doc_dir),
            "options": {k: bool(v) for k, v in (fmu_options or {}).items()},
        }
        fmu = _run_pythonfmu(args, script.name, tmp, timeout)
        problems = _validate(fmu)
        if problems:
            raise FmuValidationError(fmu.name, problems)
        dest = Path(dest_dir)
        dest.mkdir(parents=True, exist_ok=True)
        target = dest / fmu.name
        shutil.move(str(fmu), str(target))
    return target


def _check_build_arguments(script: Path, extra: list[Path], packages: Mapping[str, PathLike]) -> None:
    """Raise :class:`FmuBuildError` unless the script and every resource name are usable."""
    if not script.is_file() or script.suffix != ".py":
        raise FmuBuildError(f"slave script {script} does not exist or is not a .py file")
    module = script.stem
    if not module.isidentifier():
        raise FmuBuildError(f"slave script stem {module!r} is not a valid module name")
    origin = _importable_origin(module, ignore_dirs=[script.parent])
    if origin is not None:
        raise FmuBuildError(
            f"slave module name {module!r} collides with an importable module ({origin}); FMUs share "
            "one interpreter and the first module loaded under a name wins. Rename the script."
        )
    for p in extra:
        if not p.exists():
            raise FmuBuildError(f"project file {p} does not exist")
    resource_names = [p.name for p in extra] + list(packages) + [script.name]
    clashes = sorted({n for n in resource_names if resource_names.count(n) > 1} | (set(resource_names) & _RESERVED_RESOURCE_NAMES))
    if clashes:
        raise FmuBuildError(f"resource name clash in the FMU: {clashes} (names must be unique and not {sorted(_RESERVED_RESOURCE_NAMES)})")


def _stage_sources(stage: Path, script: Path, packages: Mapping[str, PathLike], extra: list[Path]) -> list[Path]:
    """Copy the script, the vendored packages and the project files into ``stage``;
    return the staged resources (everything but the script)."""
    stage.mkdir()
    shutil.copy2(script, stage / script.name)
    staged_files = []
    for new_name, src in packages.items():
        try:
            staged_files.append(vendor_package(src, new_name, stage))
        except VendoringError as exc:
            raise FmuBuildError(f"cannot vendor package {src} as {new_name!r}: {exc}") from exc
    for src in extra:  # next to the script, as in resources/, so build-time imports work
        target = stage / src.name
        if src.is_dir():
            shutil.copytree(src, target, ignore=shutil.ignore_patterns(*_VENDOR_IGNORE))
        else:
            shutil.copy2(src, target)
        staged_files.append(target)
    return staged_files


def _run_pythonfmu(args: dict, script_name: str, cwd: str, timeout: float) -> Path:
    """Run pythonfmu's builder in a subprocess; return the FMU it wrote."""
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _BUILD_CODE, json.dumps(args)],
            cwd=cwd, capture_output=True, text=True, timeout=timeout,
        )
    except subprocess.TimeoutExpired as exc:
        raise FmuBuildError(f"pythonfmu build of {script_name} did not finish within {timeout} s") from exc
    built = [line for line in proc.stdout.splitlines() if line.startswith("COBOTFMI_BUILT ")]
    if proc.returncode != 0 or not built:
        raise FmuBuildError(
            f"pythonfmu failed to build {script_name} (exit code {proc.returncode}):\n"
            f"{_tail(proc.stderr) or _tail(proc.stdout)}"
        )
    return Path(json.loads(built[-1][len("COBOTFMI_BUILT "):]))


def _tail(text: str, lines: int = 40) -> str:
    return "\n".join(text.strip().splitlines()[-lines:])


def _stage_documentation(documentation, target: Path) -> Optional[Path]:
    if documentation is None:
        return None
    if isinstance(documentation, str):
        target.mkdir()
        text = documentation.strip()
        if not text:
            raise FmuBuildError("documentation text is empty")
        if not text.startswith("<"):
            title = html.escape(text.splitlines()[0])
            text = (
                "<!DOCTYPE html>\n<html>\n<head><meta charset=\"utf-8\"><title>"
                f"{title}</title></head>\n<body>\n<pre>{html.escape(text)}</pre>\n</body>\n</html>\n"
            )
        (target / "index.html").write_text(text, encoding="utf-8")
        return target
    folder = Path(documentation)
    if not (folder / "index.html").is_file():
        raise FmuBuildError(
            f"documentation folder {folder} has no index.html (the FMI 2.0 entry point); "
            "pass the text as a str to have it generated"
        )
    shutil.copytree(folder, target)
    return target


def _validate(fmu: Path) -> list[str]:
    problems = list(validate_fmu(str(fmu)))
    problems += check_model_description(fmu)
    return problems


# ---------------------------------------------------------------------------
# Verification
# ---------------------------------------------------------------------------


def check_model_description(fmu: PathLike) -> list[str]:
    """Check the project's completeness rules, beyond ``fmpy.validation``.

    Rules: ``<UnitDefinitions>`` declares every unit used; every
    ScalarVariable has a non-empty description; every Real has a ``unit``;
    every ``<Outputs>`` entry has a ``dependencies`` attribute; the FMU
    contains ``documentation/index.html``, ``resources/slavemodule.txt`` and
    the slave module it names.

    Parameters
    ----------
    fmu : path-like
        FMU file.

    Returns
    -------
    list of str
        Problems found (empty if the FMU complies).
    """
    problems = []
    with zipfile.ZipFile(fmu) as zf:
        names = set(zf.namelist())
        try:
            root = ET.fromstring(zf.read("modelDescription.xml"))
        except (KeyError, ET.ParseError) as exc:
            return [f"cannot read modelDescription.xml: {exc}"]
        if "documentation/index.html" not in names:
            problems.append("documentation/index.html is missing")
        if "resources/slavemodule.txt" not in names:
            problems.append("resources/slavemodule.txt is missing")
        else:
            module = zf.read("resources/slavemodule.txt").decode("utf-8").strip()
            if f"resources/{module}.py" not in names:
                problems.append(f"resources/{module}.py (named in slavemodule.txt) is missing")
    defined = {u.get("name") for u in root.findall("UnitDefinitions/Unit")}
    variables = root.findall("ModelVariables/ScalarVariable")
    for sv in variables:
        name = sv.get("name")
        if not (sv.get("description") or "").strip():
            problems.append(f"variable {name!r} has no description")
        real = sv.find("Real")
        if real is not None:
            unit = real.get("unit")
            if not unit:
                problems.append(f"Real variable {name!r} has no unit")
            elif unit not in defined:
                problems.append(f"unit {unit!r} of variable {name!r} is not in UnitDefinitions")
    for unknown in root.findall("ModelStructure/Outputs/Unknown"):
        if unknown.get("dependencies") is None:
            index = int(unknown.get("index"))
            name = variables[index - 1].get("name") if 0 < index <= len(variables) else f"index {index}"
            problems.append(f"output {name!r} has no dependencies attribute in ModelStructure/Outputs")
    return problems


@dataclass
class RuntimeImportReport:
    """Result of :func:`probe_runtime_imports`.

    Attributes
    ----------
    forbidden_imported : list of str
        Forbidden modules present in ``sys.modules`` after the simulation.
    attempted : list of str
        Forbidden module names whose import was attempted (and blocked).
    baseline : list of str
        Forbidden modules already imported by fmpy before the FMU was loaded
        (should be empty; otherwise the probe is inconclusive).
    new_modules : dict
        ``{module name: file}`` of every module imported while the FMU ran.
    log : list of tuple
        ``(status, category, message)`` FMI log messages of the run.
    error : str or None
        ``repr`` of the exception raised by ``fmpy.simulate_fmu``, if any.
    final_values : dict
        Output values at the end of the run.
    returncode : int
        Exit code of the probe process (non-zero: it crashed after reporting,
        e.g. while a heavy module was finalised at exit).
    """

    forbidden_imported: list = field(default_factory=list)
    attempted: list = field(default_factory=list)
    baseline: list = field(default_factory=list)
    new_modules: dict = field(default_factory=dict)
    log: list = field(default_factory=list)
    error: Optional[str] = None
    final_values: dict = field(default_factory=dict)
    returncode: int = 0

    @property
    def clean(self) -> bool:
        """True if the run succeeded and nothing forbidden was imported or attempted."""
        return (
            self.error is None
            and self.returncode == 0
            and not (self.forbidden_imported or self.attempted or self.baseline)
        )


_PROBE_CODE = r"""
import json, sys
args = json.loads(sys.argv[1])
forbidden = set(args["forbidden"])
import fmpy
from fmpy import simulate_fmu
baseline = sorted(m for m in sys.modules if m.split(".")[0] in forbidden)
attempted = []
class _Blocker:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in forbidden:
            attempted.append(name)
            if args["block"]:
                raise ModuleNotFoundError("import of %r blocked by cobotfmi runtime-import probe" % name)
        return None
before = set(sys.modules)
sys.meta_path.insert(0, _Blocker())
log = []
def logger(env, instance, status, category, message):
    log.append([int(status), (category or b"").decode("utf-8", "replace"), (message or b"").decode("utf-8", "replace")])
error, final = None, {}
try:
    result = simulate_fmu(args["fmu"], stop_time=args["stop_time"], output_interval=args["step_size"],
                          start_values=args["start_values"], debug_logging=True, logger=logger)
    final = {name: float(result[name][-1]) for name in result.dtype.names}
except BaseException as exc:
    error = repr(exc)
new = {m: getattr(sys.modules[m], "__file__", None) for m in sorted(set(sys.modules) - before) if m in sys.modules}
imported = sorted(m for m in sys.modules if m.split(".")[0] in forbidden)
print("COBOTFMI_PROBE " + json.dumps({"forbidden_imported": imported, "attempted": attempted, "baseline": baseline,
                                      "new_modules": new, "log": log, "error": error, "final_values": final}),
      flush=True)
"""


def probe_runtime_imports(
    fmu: PathLike,
    forbidden: Iterable[str] = HEAVY_MODULES,
    *,
    stop_time: float = 0.1,
    step_size: float = 0.01,
    start_values: Optional[Mapping[str, object]] = None,
    block: bool = True,
    timeout: float = 120.0,
) -> RuntimeImportReport:
    """Simulate an FMU in a fresh, isolated interpreter and report its imports.

    Runs ``python -I`` (no ``PYTHONPATH``, no user site, no script directory
    on ``sys.path``) that imports only fmpy, installs an import hook for
    ``forbidden`` and runs ``fmpy.simulate_fmu`` with debug logging on.
    pythonfmu FMUs execute in the host interpreter, so ``sys.modules`` of that
    process shows exactly what the FMU imported.

    With ``block=True`` a forbidden import fails inside the FMU, which proves
    the FMU works without those modules; an FMU that needs one then fails to
    instantiate, and pythonfmu's failed-instantiation path may abort the probe
    process (heap corruption observed), reported as :class:`FmuBuildError`.
    ``block=False`` only records the imports, for diagnosis.

    Parameters
    ----------
    fmu : path-like
        FMU file.
    forbidden : iterable of str, optional
        Top-level module names the FMU must not import.
    stop_time, step_size : float, optional
        Simulation horizon and communication step [s].
    start_values : mapping, optional
        Start values passed to ``simulate_fmu``.
    block : bool, optional
        Make forbidden imports fail (default) or only record them.
    timeout : float, optional
        Seconds allowed for the subprocess.

    Returns
    -------
    RuntimeImportReport
        What happened; :attr:`RuntimeImportReport.clean` summarises it.

    Raises
    ------
    FmuBuildError
        If the subprocess crashes before reporting (e.g. segmentation fault)
        or times out.
    """
    args = {
        "fmu": str(Path(fmu).resolve()),
        "forbidden": sorted(set(forbidden)),
        "stop_time": float(stop_time),
        "step_size": float(step_size),
        "start_values": dict(start_values or {}),
        "block": bool(block),
    }
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    with tempfile.TemporaryDirectory(prefix="cobotfmi_probe_") as tmp:
        try:
            proc = subprocess.run(
                [sys.executable, "-I", "-c", _PROBE_CODE, json.dumps(args)],
                cwd=tmp, env=env, capture_output=True, text=True, timeout=timeout,
            )
        except subprocess.TimeoutExpired as exc:
            raise FmuBuildError(f"runtime-import probe of {args['fmu']} timed out after {timeout} s") from exc
    lines = [line for line in proc.stdout.splitlines() if line.startswith("COBOTFMI_PROBE ")]
    if not lines:
        raise FmuBuildError(
            f"runtime-import probe of {args['fmu']} failed (exit code {proc.returncode}):\n"
            f"{_tail(proc.stderr) or _tail(proc.stdout)}"
        )
    data = json.loads(lines[-1][len("COBOTFMI_PROBE "):])
    data["log"] = [tuple(entry) for entry in data["log"]]
    return RuntimeImportReport(returncode=proc.returncode, **data)


def simulate_checked(fmu: PathLike, **kwargs):
    """Run ``fmpy.simulate_fmu`` and raise if the FMU failed.

    pythonfmu 0.7.0 FMUs (and :class:`~cobotfmi.fmi.slavebase.CobotSlave`
    without the project's front library) report errors as ``fmi2Discard`` plus
    an ``fmi2Error`` log message; after
    a discard pythonfmu reports ``fmi2Terminated = true`` and
    ``simulate_fmu`` quietly returns a result that ends at the last
    successful time.  This wrapper enables the FMU's logging, collects the
    messages and checks the end time.

    Parameters
    ----------
    fmu : path-like
        FMU file.
    **kwargs
        Passed to ``fmpy.simulate_fmu``; ``debug_logging`` is forced on and
        a given ``logger`` is still called.

    Returns
    -------
    numpy.ndarray
        The structured result of ``simulate_fmu``.

    Raises
    ------
    FmuSimulationError
        If a message with status ``fmi2Error`` or ``fmi2Fatal`` was logged, or
        the result ends before the stop time.
    """
    messages = []
    user_logger = kwargs.pop("logger", None)

    def logger(env, instance, status, category, message):
        messages.append(
            (int(status), (category or b"").decode("utf-8", "replace"), (message or b"").decode("utf-8", "replace"))
        )
        if user_logger is not None:
            user_logger(env, instance, status, category, message)

    kwargs["debug_logging"] = True
    result = simulate_fmu(str(fmu), logger=logger, **kwargs)
    stop_time = kwargs.get("stop_time")
    if stop_time is None:
        experiment = read_model_description(str(fmu)).defaultExperiment
        start = kwargs.get("start_time")
        if start is None:
            start = experiment.startTime if experiment is not None and experiment.startTime is not None else 0.0
        stop_time = experiment.stopTime if experiment is not None and experiment.stopTime is not None else float(start) + 1.0
    stop_time = float(stop_time)
    end = float(result["time"][-1]) if len(result) else float("nan")
    errors = [m for status, _, m in messages if status >= 3]
    early = not end >= stop_time - 1e-9 * max(1.0, abs(stop_time))
    if errors or early:
        reasons = ([f"stopped at t={end!r} s instead of {stop_time!r} s"] if early else []) + (
            [f"{len(errors)} error message(s) logged"] if errors else []
        )
        reason = "; ".join(reasons)
        listing = "\n".join(f"  - {m}" for m in errors) or "  (no error message was logged)"
        raise FmuSimulationError(f"simulation of {Path(fmu).name} failed ({reason}):\n{listing}", messages, result)
    return result
