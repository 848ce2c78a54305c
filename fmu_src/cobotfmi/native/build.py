"""Build the native FMUs: plain C99 FMI 2.0 FMUs (co-simulation and model exchange from one
binary), no Python at run time.

For each role (``cobot``, ``controller``, ``operator``) and architecture this writes
into a staging directory ``sources/`` with

* the generic runtime (``runtime/*.c``, ``*.h``) the role needs (docs/native.md),
* the FMI 2.0 headers (from fmpy's ``c-code``),
* ``config.h`` and ``model_variables.h`` generated from the pythonfmu slave's
  declarations (:mod:`.model_description`),
* ``arch_maps.c``, the architecture's kinematic maps printed as C
  (:func:`cobotfmi.native.codegen.architecture_c_source`),

compiles them with the system C compiler into ``binaries/linux64/<id>.so``
(``-std=c99 -O3 -fno-math-errno -fPIC -shared -fvisibility=hidden``, with ``-flto`` where
the toolchain has it: only the ``fmi2*`` functions are exported; linked against libc and
libm only) -- or, with ``platforms``, cross-compiles them with ``zig cc`` for ``linux64``
(glibc 2.17), ``win64``, ``darwin64`` (universal) and ``aarch64-linux`` (:mod:`.cross`) --
and zips them with the
modelDescription.xml (listing the sources in ``SourceFiles``, so that any tool can
compile the FMU for another platform) and ``documentation/index.html``.

The GUID is derived from everything that goes into the FMU except the date, so an
FMU is *stale* exactly when a rebuild would give it another GUID
(:func:`native_fmu_is_current`).
"""

from __future__ import annotations

import hashlib
import html
import os
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from . import cross
from . import model_description as md

RUNTIME = Path(__file__).resolve().parent / "runtime"

#: The C files compiled per role (docs/native.md), arch_maps.c generated.
ROLE_SOURCES = {
    "operator": ["fmi2_functions.c", "model_operator.c", "cobot_operator.c", "cobot_force.c",
                 "cobot_parse.c"],
    "cobot": ["fmi2_functions.c", "model_plant.c", "cobot_plant.c", "cobot_force_plant.c",
              "cobot_kinematics.c", "cobot_linalg.c", "cobot_parse.c", "cobot_perturbation.c",
              "arch_maps.c"],
    "controller": ["fmi2_functions.c", "model_controller.c", "cobot_controller.c", "cobot_walls.c",
                   "cobot_plant.c", "cobot_force_plant.c", "cobot_kinematics.c", "cobot_linalg.c",
                   "cobot_paths.c", "cobot_parse.c", "arch_maps.c"],
}
FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
GENERATED = ("config.h", "model_variables.h", "arch_maps.c")
#: -O3 -fno-math-errno: the same IEEE arithmetic as -O2 (no -ffast-math, no FMA contraction
#: under -std=c99; bit-identical results), but sin and cos of one angle merged into one
#: sincos, sqrt inlined and the maps' loops unrolled (docs/native.md, "Measured speed").
CFLAGS = ("-std=c99", "-O3", "-fno-math-errno", "-fPIC", "-shared", "-fvisibility=hidden")
#: Tried first, the build falls back to CFLAGS alone where the toolchain cannot (clang
#: without its linker plug-in): the library then computes the same, only a little slower
#: (inlining across the runtime's files; 8 % less time per Scooter step in the C host).
LTO_FLAGS = ("-flto",)
PLATFORM = "linux64"
#: The hand-compile commands of documentation/index.html and docs/native.md, per toolchain:
#: (what it builds, the command with {library} and {files}), the files being SourceFiles.
COMPILE_COMMANDS = (
    ("Linux, gcc or clang -> binaries/linux64/{identifier}.so",
     "cc " + " ".join(CFLAGS) + " -I. -o {identifier}.so {files} -lm"),
    ("macOS, clang -> binaries/darwin64/{identifier}.dylib",
     "clang " + " ".join(CFLAGS) + " -I. -o {identifier}.dylib {files}"),
    ("Windows, a Visual Studio developer prompt -> binaries/win64/{identifier}.dll",
     "cl /nologo /O2 /LD /I. {files} /Fe:{identifier}.dll"),
    ("any of them from Linux with zig (pip install ziglang), e.g. win64",
     "python -m ziglang cc -target x86_64-windows-gnu " + " ".join(cross.ZIG_CFLAGS)
     + " -shared -s -I. -o {identifier}.dll {files}"),
)


class NativeBuildError(RuntimeError):
    """A native FMU could not be built (no C compiler, a compile error, invalid FMU)."""


def find_c_compiler():
    """The C compiler to use: ``$CC``, else ``cc``, ``gcc`` or ``clang`` on the PATH.

    Raises
    ------
    NativeBuildError
        If none is found, saying what to install or set.
    """
    candidates = [os.environ["CC"]] if os.environ.get("CC") else ["cc", "gcc", "clang"]
    for name in candidates:
        found = shutil.which(name)
        if found:
            return found
    raise NativeBuildError(
        "no C compiler found (tried " + ", ".join(repr(c) for c in candidates) + " on the PATH); "
        "the native FMUs are compiled at build time: install gcc or clang (e.g. "
        "'apt-get install gcc'), or set CC to the compiler's path")


def fmi_header_directory():
    """fmpy's copy of the FMI 2.0 standard headers."""
    import fmpy
    return Path(fmpy.__file__).parent / "c-code"


def _headers_for(role):
    """The runtime headers shipped with a role: all of them (small, and any .c may need any)."""
    return sorted(p.name for p in RUNTIME.glob("*.h"))


def stage_sources(directory, role, architecture=None, guid="{00000000-0000-0000-0000-000000000000}",
                  variables=None):
    """Write the FMU's ``sources/`` into ``directory``; return the .c file names.

    Raises
    ------
    NativeBuildError
        If a runtime file of the role is missing from ``runtime/``.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    sources = ROLE_SOURCES[role]
    missing = [name for name in sources + _headers_for(role)
               if name not in GENERATED and not (RUNTIME / name).is_file()]
    if missing:
        raise NativeBuildError(f"the native runtime lacks {missing} (expected in {RUNTIME})")
    for name in sources + _headers_for(role):
        if name not in GENERATED:
            shutil.copyfile(RUNTIME / name, directory / name)
    for name in FMI_HEADERS:
        shutil.copyfile(fmi_header_directory() / name, directory / name)
    identifier = md.model_identifier(role, architecture)
    (directory / "config.h").write_text(md.config_header(variables, identifier, guid, role, architecture))
    (directory / "model_variables.h").write_text(md.variables_header(variables))
    if "arch_maps.c" in sources:
        from .codegen import architecture_c_source
        (directory / "arch_maps.c").write_text(architecture_c_source(architecture))
    return list(sources)


def compile_library(sources_dir, source_files, output, compiler=None):
    """Compile the sources into the shared library ``output``.

    Raises
    ------
    NativeBuildError
        With the compiler's messages, if compilation fails.
    """
    compiler = compiler or find_c_compiler()
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    command = [compiler, *CFLAGS, f"-I{sources_dir}", "-o", str(output),
               *[str(Path(sources_dir) / name) for name in source_files], "-lm"]
    try:
        try:   # link-time optimisation first: same results, 8 % faster; not every toolchain has it
            subprocess.run([*command[:1], *LTO_FLAGS, *command[1:]], check=True,
                           capture_output=True, text=True, timeout=300)
        except subprocess.CalledProcessError:
            subprocess.run(command, check=True, capture_output=True, text=True, timeout=300)
    except subprocess.CalledProcessError as error:
        raise NativeBuildError(f"compiling {output.name} failed ({' '.join(command)}):\n"
                               f"{error.stderr[-4000:]}") from None
    except OSError as error:
        raise NativeBuildError(f"cannot run the C compiler {compiler}: {error}") from None
    return output


def compile_commands(identifier, source_files):
    """[(what, command)] to compile an FMU's ``sources/`` by hand, from its SourceFiles list."""
    files = " ".join(source_files)
    return [(what.format(identifier=identifier),
             command.format(identifier=identifier, files=files)) for what, command in COMPILE_COMMANDS]


def documented_compile_commands():
    """The Markdown block of docs/native.md with every role's commands (one source: ROLE_SOURCES).

    ``python -m cobotfmi.native.build --print-compile-commands`` prints it.
    """
    from ..cobots import ARCHITECTURES
    jib = ARCHITECTURES["Jib"]
    blocks = []
    for role, architecture in (("controller", jib), ("cobot", jib), ("operator", None)):
        identifier = md.model_identifier(role, architecture)
        lines = [f"# {identifier}; every {md.ROLES[role][2]} FMU compiles these files"]
        for what, command in compile_commands(identifier, ROLE_SOURCES[role]):
            lines += [f"# {what}", command]
        blocks.append("\n".join(lines))
    return "```sh\n" + "\n\n".join(blocks) + "\n```\n"


def documentation(role, architecture, identifier, root):
    """``documentation/index.html``: what the FMU computes, where from, how to rebuild it."""
    cls = md.slave_class(role, architecture)
    doc = html.escape(type.mro(cls)[1].__doc__.strip())
    parts = [f"<h1>{identifier}</h1>",
             f"<p>The {html.escape(md.ROLES[role][2])} of the cobotfmi project, after Gillespie, "
             "Colgate and Peshkin, <i>A General Framework for Cobot Control</i> (2001), as a "
             "native FMI 2.0 FMU for co-simulation and model exchange (one binary, one model "
             "behind both): plain C99 that needs only the C library and libm, no Python.</p>", f"<pre>{doc}</pre>"]
    if architecture is not None:
        parts.append(f"<h2>Architecture {html.escape(architecture.name)}</h2>"
                     f"<p>{html.escape(architecture.description)}</p><p>Its kinematic maps, "
                     "derived symbolically from the declaration, are printed as C in "
                     "sources/arch_maps.c.</p>")
    files = [f.get("name") for f in root.find("CoSimulation/SourceFiles")]
    commands = "".join(f"<li>{html.escape(what)}:<br><code>{html.escape(command)}</code></li>"
                       for what, command in compile_commands(identifier, files))
    parts.append("<h2>Rebuilding on another platform</h2><p>The sources are in sources/ "
                 "(listed in modelDescription.xml under SourceFiles). With fmpy: "
                 "<code>fmpy.build.build_platform_binary(unzipped_fmu_dir)</code> (CMake). Or "
                 f"by hand, in sources/:</p><ul>{commands}</ul><p>then put the library into "
                 "binaries/&lt;platform&gt;/.</p>")
    parts.append("<p>Every variable's unit, description and range are in modelDescription.xml. "
                 "Illegal calls, values that are not finite or out of [min, max], and invalid "
                 "parameters return fmi2Error with a log message naming the variable.</p>")
    return "<html><body>" + "\n".join(parts) + "</body></html>"


def _fingerprint(role, architecture, root, stage):
    """A digest of everything that goes into the FMU except GUID and date."""
    digest = hashlib.sha256()
    probe = ET.fromstring(ET.tostring(root))
    probe.set("guid", "")
    probe.set("generationDateAndTime", "")
    digest.update(ET.tostring(probe))
    for path in sorted(Path(stage).iterdir()):
        if path.name != "config.h":
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
    digest.update(" ".join(CFLAGS).encode())
    return digest.hexdigest()


def expected_guid(role, architecture=None):
    """The GUID a build of this FMU from the current sources gets."""
    with tempfile.TemporaryDirectory(prefix="cobotfmi-native-") as tmp:
        return _prepare(role, architecture, Path(tmp))[0]


def _prepare(role, architecture, tmp):
    """Stage sources and description; return (guid, description root, source files)."""
    pythonfmu_root = md.with_model_exchange(md.pythonfmu_description(role, architecture), role,
                                            architecture)
    variables = md.variables_of(pythonfmu_root)
    stage = tmp / "sources"
    files = stage_sources(stage, role, architecture, variables=variables)
    fingerprint = _fingerprint(role, architecture, pythonfmu_root, stage)
    guid = "{" + str(uuid.UUID(fingerprint[:32])) + "}"
    identifier = md.model_identifier(role, architecture)
    (stage / "config.h").write_text(md.config_header(variables, identifier, guid, role, architecture))
    root = md.native_description(pythonfmu_root, guid, files)
    return guid, root, files


_HOST_EXTENSION = {"darwin": ".dylib", "win32": ".dll"}.get(sys.platform, ".so")


def resolve_platforms(platforms):
    """``platforms`` (text, or already [(folder, cross)]) as [(folder, cross)].

    Raises
    ------
    NativeBuildError
        For an unknown platform name, or zig missing when one is to be cross-compiled:
        one line naming what to install.
    """
    try:
        chosen = (cross.parse_platforms(platforms) if isinstance(platforms, str) or platforms is None
                  else list(platforms))
        if any(is_cross for _, is_cross in chosen):
            cross.zig_command()
    except cross.CrossBuildError as error:
        raise NativeBuildError(str(error)) from None
    return chosen


def build_native_fmu(role, out_dir, architecture=None, validate=True, compiler=None, platforms="host"):
    """Build one native FMU (``Operator.fmu``, ``<Name>Cobot.fmu`` or ``<Name>Controller.fmu``).

    Parameters
    ----------
    role : {"operator", "cobot", "controller"}
    out_dir : path-like
        Directory for the FMU (created; an FMU of the same name is replaced).
    architecture : Architecture, optional
        Required for ``cobot`` and ``controller``.
    validate : bool
        Run ``fmpy.validation.validate_fmu`` on the result.
    platforms : str or list of (folder, cross)
        ``"host"`` (the system C compiler into this machine's folder, e.g. linux64),
        ``"all"`` (zig: linux64, win64, darwin64, aarch64-linux) or a comma-separated list
        of those folders and ``host`` (:func:`cobotfmi.native.cross.parse_platforms`).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    NativeBuildError
        No C compiler, no zig for a cross build, a compile error, or validation problems.
    """
    if role not in md.ROLES:
        raise NativeBuildError(f"role {role!r}; expected one of {sorted(md.ROLES)}")
    if (role == "operator") != (architecture is None):
        raise NativeBuildError(f"the {role} FMU {'takes no' if role == 'operator' else 'needs an'} "
                               "architecture")
    chosen = resolve_platforms(platforms)
    if any(not is_cross for _, is_cross in chosen):
        compiler = compiler or find_c_compiler()
    identifier = md.model_identifier(role, architecture)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="cobotfmi-native-") as tmp:
        tmp = Path(tmp)
        guid, root, files = _prepare(role, architecture, tmp)
        libraries = []
        for folder, _ in chosen:
            platform = cross.PLATFORMS.get(folder)
            name = platform.library_name(identifier) if platform else f"{identifier}{_HOST_EXTENSION}"
            libraries.append((folder, tmp / "binaries" / folder / name))
        for (folder, is_cross), (_, library) in zip(chosen, libraries):
            if not is_cross:
                compile_library(tmp / "sources", files, library, compiler)
        crossed = [(folder, library) for (folder, is_cross), (_, library) in zip(chosen, libraries)
                   if is_cross]
        if crossed:
            try:
                cross.compile_platforms([f for f, _ in crossed], tmp / "sources", files,
                                        [library for _, library in crossed])
            except cross.CrossBuildError as error:
                raise NativeBuildError(str(error)) from None
        staged = tmp / f"{identifier}.fmu"
        ET.indent(root)
        with zipfile.ZipFile(staged, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("modelDescription.xml",
                             ET.tostring(root, encoding="UTF-8", xml_declaration=True))
            for path in sorted((tmp / "sources").iterdir()):
                archive.write(path, f"sources/{path.name}")
            for folder, library in libraries:
                archive.write(library, f"binaries/{folder}/{library.name}")
            archive.writestr("documentation/index.html", documentation(role, architecture, identifier, root))
        if validate:
            from fmpy.validation import validate_fmu
            problems = validate_fmu(str(staged))
            if problems:
                raise NativeBuildError(f"{staged.name} failed validation: {problems}")
        target = out_dir / staged.name
        shutil.move(str(staged), str(target))
    return target


def build_native_architecture_fmus(architecture, out_dir, **options):
    """``<Name>Cobot.fmu`` and ``<Name>Controller.fmu`` of one architecture."""
    return [build_native_fmu(role, out_dir, architecture, **options) for role in ("cobot", "controller")]


def build_native_all(out_dir="models/native", architectures=None, progress=print, platforms="host"):
    """The Operator and, per architecture (default: the built-in ones), its two FMUs.

    ``platforms`` as :func:`build_native_fmu` (checked before anything is built).
    """
    from ..cobots import ARCHITECTURES
    architectures = list(ARCHITECTURES.values()) if architectures is None else list(architectures)
    chosen = resolve_platforms(platforms)
    compiler = find_c_compiler() if any(not is_cross for _, is_cross in chosen) else None
    fmus = [build_native_fmu("operator", out_dir, compiler=compiler, platforms=chosen)]
    if progress:
        progress(f"built {fmus[-1]}")
    for architecture in architectures:
        for fmu in build_native_architecture_fmus(architecture, out_dir, compiler=compiler,
                                                  platforms=chosen):
            fmus.append(fmu)
            if progress:
                progress(f"built {fmu}")
    return fmus


def native_fmu_is_current(fmu, role, architecture=None):
    """Whether ``fmu`` exists and is what a build from the current sources would give."""
    fmu = Path(fmu)
    if not fmu.is_file():
        return False
    try:
        with zipfile.ZipFile(fmu) as archive:
            guid = ET.fromstring(archive.read("modelDescription.xml")).get("guid")
    except (zipfile.BadZipFile, KeyError, ET.ParseError):
        return False
    return guid == expected_guid(role, architecture)


def ensure_native_fmus(architectures, out_dir, progress=None):
    """Build the Operator and the architectures' FMUs into ``out_dir`` where missing or stale."""
    out_dir = Path(out_dir)
    wanted = [("operator", None)] + [(role, a) for a in architectures for role in ("cobot", "controller")]
    built = []
    for role, architecture in wanted:
        fmu = out_dir / f"{md.model_identifier(role, architecture)}.fmu"
        if not native_fmu_is_current(fmu, role, architecture):
            built.append(build_native_fmu(role, out_dir, architecture))
            if progress:
                progress(f"built {built[-1]}")
    return built


if __name__ == "__main__":  # pragma: no cover - python -m cobotfmi.native.build OUT
    if sys.argv[1:] == ["--print-compile-commands"]:   # the block of docs/native.md
        print(documented_compile_commands(), end="")
    else:
        build_native_all(sys.argv[1] if len(sys.argv) > 1 else "models/native")
