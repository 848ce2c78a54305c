"""The ``cobot-fmi`` command line.

Sub-commands
------------
list                 the scenarios and cobots that are built in
build                build the FMUs (Operator, and a Cobot and a Controller per architecture)
run SCENARIO ...     run scenarios (names, ``all``, or ``FILE.py:NAME`` for a scenario
                     declared in a file of your own) through the FMUs (or, with
                     ``--engine reference``, the reference simulator) and write CSV
                     results and figures
run-system FILE      run a system described in a TOML file with the project's master
export-system        write the scenarios' system descriptions (TOML) into a directory
"""

import argparse
import sys
from pathlib import Path

from .core.errors import CobotValueError


#: Modules that add sub-commands through a ``register_cli(subparsers)`` function.
OPTIONAL_COMMANDS = ("analysis", "ssp")


def resolve_scenarios(names):
    """Scenario objects for names, ``all`` or ``file.py:name``."""
    from .architecture import load_architecture
    from .scenarios import SCENARIOS, get_scenario

    chosen = []
    for name in names:
        if name == "all":
            chosen.extend(SCENARIOS.values())
        elif ".py:" in name or name.endswith(".py"):
            file, _, key = name.partition(":")
            _, module = load_architecture(file)
            scenarios = getattr(module, "SCENARIOS", {})
            if not key:
                chosen.extend(scenarios.values())
            elif key in scenarios:
                chosen.append(scenarios[key])
            else:
                raise KeyError(f"{file} defines no scenario {key!r}; it defines {sorted(scenarios)}")
        else:
            chosen.append(get_scenario(name))
    return chosen


def command_list(args):
    from .cobots import ARCHITECTURES
    from .scenarios import SCENARIOS
    print("Scenarios:")
    for name, scenario in SCENARIOS.items():
        print(f"  {name:18s} {scenario.description}")
    print("Cobots:")
    for name, architecture in ARCHITECTURES.items():
        print(f"  {name:18s} {architecture.description}")
    return 0


def _architectures(files):
    from .architecture import load_architecture
    from .cobots import ARCHITECTURES
    architectures = dict(ARCHITECTURES)
    for file in files or ():
        architecture, _ = load_architecture(file)
        architectures[architecture.name] = architecture
    return list(architectures.values())


def ensure_fmus(scenarios, models):
    """Build the FMUs the scenarios need into ``models`` if any is missing or stale."""
    from .cosim import fmu_names
    from .fmi.build import build_all
    models = Path(models)
    needed = {}
    for scenario in scenarios:
        needed[scenario.architecture.name] = scenario.architecture
    sources = sorted((Path(__file__).parent / "core").glob("*.py")) + sorted(
        (Path(__file__).parent / "fmi").glob("*.py"))
    newest_source = max(p.stat().st_mtime for p in sources)
    missing = []
    for architecture in needed.values():
        for name in (*fmu_names(architecture), "Operator.fmu"):
            fmu = models / name
            if not fmu.is_file() or fmu.stat().st_mtime < newest_source:
                missing.append(architecture)
                break
    if missing:
        print(f"cobot-fmi: building FMUs into {models} for {[a.name for a in missing]}", file=sys.stderr)
        build_all(models, missing, progress=None)


def _models_directory(args, attribute):
    """The FMU directory: as given, else models/ (pythonfmu) or models/native/ (native)."""
    given = getattr(args, attribute)
    if given is not None:
        return given
    return "models/native" if getattr(args, "backend", "pythonfmu") == "native" else "models"


def command_build(args):
    args.out = _models_directory(args, "out")
    if args.backend == "native":
        from .native import build_native_all
        build_all = build_native_all
    else:
        from .fmi.build import build_all
    fmus = build_all(args.out, _architectures(args.architecture), progress=None)
    for fmu in fmus:
        print(f"built {fmu}")
    return 0


def command_export_system(args):
    from .cosim import system_toml
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for scenario in resolve_scenarios(args.scenarios):
        path = out / f"{scenario.name}.toml"
        path.write_text(system_toml(scenario, step_size=args.step))
        print(f"wrote {path}")
    return 0


def command_run_system(args):
    from .master import run_system
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    csv = out / f"{Path(args.system).stem}.csv"
    results = run_system(args.system, out_csv=csv, quiet=args.quiet, models_dir=args.models)
    print(f"{Path(args.system).stem}: {results.n_steps} steps in {results.wall_time:.2f} s "
          f"({results.real_time_factor:.1f} x real time); wrote {csv}")
    return 0


def command_run(args):
    from .plots import scenario_figures
    from .simulate import simulate_reference

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    scenarios = resolve_scenarios(args.scenarios)
    args.models = _models_directory(args, "models")
    if args.engine == "fmi":
        from .cosim import simulate_fmi
        if args.backend == "native":
            from .native import ensure_native_fmus
            ensure_native_fmus({s.architecture.name: s.architecture for s in scenarios}.values(),
                               args.models, progress=lambda text: print(f"cobot-fmi: {text}",
                                                                        file=sys.stderr))
        else:
            ensure_fmus(scenarios, args.models)
    for scenario in scenarios:
        built = scenario.build()
        if args.engine == "fmi":
            result = simulate_fmi(scenario, args.models, step_size=args.step, quiet=args.quiet)
        else:
            result = simulate_reference(scenario)
        csv = result.write_csv(out / f"{scenario.name}.csv")
        figures = [] if args.no_figures else scenario_figures(built, result, out)
        distance = result["path_distance"]
        print(f"{scenario.name}: {result.engine} engine, {result.time[-1]:g} s simulated in "
              f"{result.wall_time:.2f} s; path distance {distance[0]:.3g} -> {distance[-1]:.3g}; "
              f"wrote {csv}" + (f" and {len(figures)} figures" if figures else ""))
    return 0


BACKEND_HELP = ("pythonfmu: FMUs that run the Python core (default); native: plain C FMUs that "
                "need only libc and libm (for Modelica and system tools; same variables)")


def build_parser():
    parser = argparse.ArgumentParser(
        prog="cobot-fmi",
        description="Cobot path-following control (Gillespie, Colgate & Peshkin 2001) as FMI components.")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("list", help="list the built-in scenarios and cobots")
    p.set_defaults(func=command_list)
    p = sub.add_parser("build", help="build the FMUs")
    p.add_argument("--out", default=None,
                   help="output directory (default: models, or models/native with --backend native)")
    p.add_argument("--architecture", action="append", metavar="FILE.py",
                   help="also build the FMUs of the ARCHITECTURE declared in FILE.py (repeatable)")
    p.add_argument("--backend", choices=("pythonfmu", "native"), default="pythonfmu",
                   help=BACKEND_HELP)
    p.set_defaults(func=command_build)
    p = sub.add_parser("run", help="run scenarios and write CSV results and figures")
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO",
                   help="a scenario name, 'all', or FILE.py:NAME")
    p.add_argument("--out", default="results", help="output directory (default: results)")
    p.add_argument("--engine", choices=("fmi", "reference"), default="fmi",
                   help="fmi: co-simulate the FMUs with the project's master (default); "
                        "reference: the scipy reference simulator")
    p.add_argument("--models", default=None,
                   help="directory of the FMUs; missing or stale ones are built (default: models, "
                        "or models/native with --backend native)")
    p.add_argument("--backend", choices=("pythonfmu", "native"), default="pythonfmu",
                   help=BACKEND_HELP)
    p.add_argument("--step", type=float, default=0.001,
                   help="communication step of the co-simulation in s (default: 0.001)")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument("--no-figures", action="store_true", help="write CSV only")
    p.set_defaults(func=command_run)
    p = sub.add_parser("run-system", help="run a system described in a TOML file")
    p.add_argument("system", metavar="FILE.toml")
    p.add_argument("--models", default="models", help="directory of the FMUs (default: models)")
    p.add_argument("--out", default="results", help="output directory (default: results)")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=command_run_system)
    p = sub.add_parser("export-system", help="write scenarios as system descriptions (TOML)")
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO")
    p.add_argument("--out", default="scenarios", help="output directory (default: scenarios)")
    p.add_argument("--step", type=float, default=0.001, help="communication step in s")
    p.set_defaults(func=command_export_system)
    for module in OPTIONAL_COMMANDS:
        try:
            register = __import__(f"cobotfmi.{module}", fromlist=["register_cli"]).register_cli
        except (ImportError, AttributeError):
            continue
        register(sub)
    return parser


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (CobotValueError, KeyError, FileNotFoundError, ValueError, RuntimeError) as error:
        message = error.args[0] if isinstance(error, KeyError) and error.args else error
        print(f"cobot-fmi: error: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
