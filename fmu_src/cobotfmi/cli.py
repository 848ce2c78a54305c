"""The ``cobot-fmi`` command line.

Sub-commands
------------
list                 the scenarios and cobots that are built in
build                build the FMUs (Operator, and a Cobot and a Controller per architecture)
run SCENARIO ...     run scenarios (names, ``all``, ``force`` for the force-driven ones, or
                     ``FILE.py:NAME`` for a scenario declared in a file of your own)
                     through the FMUs (or, with
                     ``--engine reference``, the reference simulator) and write CSV
                     results and figures
run-system FILE      run a system described in a TOML file with the project's engine
export-system        write the scenarios' system descriptions (TOML) into a directory
export-ssp           write the scenarios as SSP 1.0 archives
run-ssp FILE.ssp     run an SSP archive with libcosim or fmpy's SSP simulator
analyze SCENARIO ... check the outer-loop design against simulations
sweep SPEC.toml      run a study (grid and random axes over scenario settings) on a Dask
                     cluster or serially, write Parquet/CSV results and REPORT.md
"""

import argparse
import math
import os
import sys
import tempfile
from pathlib import Path

try:
    from .core.errors import CobotValueError
    from . import interrupt
except KeyboardInterrupt:  # Ctrl-C before main() has installed its handlers
    print("cobot-fmi: start-up: interrupted by SIGINT", file=sys.stderr)
    raise SystemExit(130) from None

# Everything else is imported inside the command that needs it: ``--help`` and ``list``
# start without scipy, python-control, matplotlib, fmpy or dask
# (tests/test_cli_startup.py, benchmarks/bench_cli_startup.py).


def seconds(text):
    """argparse type of a time in s: a finite number > 0 (not 0, negative, nan or inf)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not math.isfinite(value) or not value > 0:
        raise argparse.ArgumentTypeError(f"expected a finite number of seconds > 0, got {text!r}")
    return value


def output_directory(path, option="--out"):
    """The output directory `path`, created if missing; a clear error unless it is writable.

    Checked by creating (and removing) a file there, so that a run that would
    fail to write its results is refused before it starts.
    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise CobotValueError(f"{option} {out}: is an existing file, not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out, prefix=".cobot-fmi-write-check-"):
            pass
    except OSError as error:
        raise CobotValueError(f"{option} {out}: cannot write there: {error.strerror}") from None
    return out


def resolve_scenarios(names):
    """Scenario objects for names, ``all`` (every built-in scenario), ``paper`` (the
    path-following ones), ``force`` (the force-driven ones) or ``file.py:name``."""
    from .architecture import load_architecture
    from .scenarios import FORCE_SCENARIOS, SCENARIOS, get_scenario

    chosen = []
    for name in names:
        if name == "all":
            chosen.extend(SCENARIOS.values())
            chosen.extend(FORCE_SCENARIOS.values())
        elif name == "paper":
            chosen.extend(SCENARIOS.values())
        elif name == "force":
            chosen.extend(FORCE_SCENARIOS.values())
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
    from .scenarios import FORCE_SCENARIOS, SCENARIOS
    print("Scenarios:")
    for name, scenario in SCENARIOS.items():
        print(f"  {name:18s} {scenario.description}")
    print("Force-driven scenarios (the operator pushes: free mode, virtual walls; 'force' runs all):")
    for name, scenario in FORCE_SCENARIOS.items():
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


def _progress_message(message):
    print(f"cobot-fmi: {message}", file=sys.stderr)


def ensure_fmus(scenarios, models, backend="pythonfmu"):
    """Build the FMUs the scenarios need into ``models`` if any is missing or stale."""
    from . import backends
    backends.ensure_fmus([s.architecture for s in scenarios], models, backend, progress=_progress_message)


def _models_directory(args, attribute):
    """The FMU directory: as given, else models/ (pythonfmu) or models/native/ (native)."""
    given = getattr(args, attribute)
    if given is not None:
        return given
    return "models/native" if getattr(args, "backend", "pythonfmu") == "native" else "models"


def command_build(args):
    from . import native
    from .fmi import build
    args.out = _models_directory(args, "out")
    if args.backend == "native":
        fmus = native.build_native_all(args.out, _architectures(args.architecture), progress=None,
                                       platforms=args.platforms)
    elif args.platforms != "host":
        raise ValueError(f"--platforms {args.platforms} needs --backend native (the pythonfmu "
                         "FMUs carry the binary pythonfmu ships for this machine)")
    else:
        fmus = build.build_all(args.out, _architectures(args.architecture), progress=None)
    for fmu in fmus:
        print(f"built {fmu}")
    return 0


def command_export_system(args):
    from .cosim import system_toml
    out = output_directory(args.out)
    for scenario in resolve_scenarios(args.scenarios):
        path = out / f"{scenario.name}.toml"
        path.write_text(system_toml(scenario, step_size=args.step))
        print(f"wrote {path}")
    return 0


def command_run_system(args):
    from .cosim import run_system
    out = output_directory(args.out)
    csv = out / f"{Path(args.system).stem}.csv"
    results = run_system(args.system, out_csv=csv, quiet=args.quiet, models_dir=args.models)
    print(f"{Path(args.system).stem}: {results.n_steps} steps in {results.wall_time:.2f} s "
          f"({results.real_time_factor:.1f} x real time); wrote {csv}")
    return 0


def command_run(args):
    from .cosim import simulate_fmi
    from .simulate import simulate_reference
    out = output_directory(args.out)
    scenarios = resolve_scenarios(args.scenarios)
    args.models = _models_directory(args, "models")
    if args.engine == "fmi":
        ensure_fmus(scenarios, args.models, args.backend)
    for scenario in scenarios:
        built = scenario.build()
        csv = out / f"{scenario.name}.csv"
        if args.engine == "fmi":  # the engine writes the CSV file while it steps
            result = simulate_fmi(scenario, args.models, step_size=args.step, out_csv=csv, quiet=args.quiet)
        else:
            result = simulate_reference(scenario)
            result.write_csv(csv)
        figures = [] if args.no_figures else _figures(built, result, out)
        print(f"{scenario.name}: {result.engine} engine, {result.time[-1]:g} s simulated in "
              f"{result.wall_time:.2f} s; {_run_summary(scenario, result)}; "
              f"wrote {csv}" + (f" and {len(figures)} figures" if figures else ""))
    return 0


def _figures(built, result, out):
    from .plots import scenario_figures  # matplotlib: only when figures are drawn
    return scenario_figures(built, result, out)


def _run_summary(scenario, result):
    """What a run's one-line report says about the motion."""
    from .cosim.scenario_system import is_force_driven
    if not is_force_driven(scenario):
        distance = result["path_distance"]
        return f"path distance {distance[0]:.3g} -> {distance[-1]:.3g}"
    E, W, D = result["kinetic_energy"], result["work"], result["dissipation"]
    balance = abs((E[-1] - E[0]) - (W[-1] - D[-1]))
    text = (f"speed {result['v'][0]:.3g} -> {result['v'][-1]:.3g} m/s, energy balance "
            f"|dE - (W - D)| = {balance:.2g} J")
    if getattr(scenario, "walls", None):
        text += (f", {int(result['contact_count'][-1])} wall contact(s), nearest wall distance "
                 f"{result['wall_distance'].min():.3g} m")
    return text


def command_export_ssp(args):
    """``cobot-fmi export-ssp``: write and validate SCENARIO.ssp for each scenario."""
    from .ssp import SspError, export_ssp, validate_ssp
    out = output_directory(args.out)
    for scenario in resolve_scenarios(args.scenarios):
        path = export_ssp(scenario, out, models_dir=args.models, step_size=args.step)
        problems = validate_ssp(path)
        if problems:
            raise SspError(f"{path} is not valid:\n" + "\n".join(problems))
        print(f"wrote {path}")
    return 0


def command_run_ssp(args):
    """``cobot-fmi run-ssp``: run an SSP archive with libcosim or fmpy's SSP simulator."""
    from .cosim import RECORDED
    from .ssp import libcosim_version, run_ssp_fmpy, run_ssp_libcosim
    runner = {"fmpy": run_ssp_fmpy, "libcosim": run_ssp_libcosim}[args.engine]
    if args.engine == "libcosim":
        try:
            libcosim_version()
        except ImportError as error:
            raise CobotValueError(f"run-ssp --engine libcosim (the default) needs libcosimpy: {error}; "
                                  f"install it, or run with --engine fmpy") from None
    out = output_directory(args.out)
    result = runner(args.ssp, step_size=args.step, stop_time=args.stop, output_interval=args.output_interval,
                    record=RECORDED)
    csv = result.write_csv(out / f"{Path(args.ssp).stem}-{args.engine}.csv")
    print(f"{Path(args.ssp).name}: {args.engine}, {result.time[-1]:g} s simulated in "
          f"{result.wall_time:.2f} s; wrote {csv}")
    return 0


def command_analyze(args):
    """``cobot-fmi analyze``: write SCENARIO-analysis.md and figures for each scenario."""
    from .analysis import analyze_scenario, write_report
    from .cosim import SimulationError, fmus_present
    from .cosim.scenario_system import is_force_driven
    from .fmi import build
    output_directory(args.out)
    scenarios = resolve_scenarios(args.scenarios)
    # 'all' and 'force' take in force-driven scenarios; only ones named are an error
    force_driven = [s.name for s in scenarios if is_force_driven(s)]
    scenarios = [s for s in scenarios if not is_force_driven(s)]
    if not scenarios or any(name in args.scenarios for name in force_driven):
        raise CobotValueError(
            f"analyze checks the outer-loop design of path following at a given speed profile; "
            f"{', '.join(force_driven)} {'is' if len(force_driven) == 1 else 'are'} force-driven"
            f": run them with `cobot-fmi run` (docs/force.md has their checks)")
    models = Path(args.models)
    if not all(fmus_present(models, s.architecture) for s in scenarios):
        print(f"cobot-fmi analyze: FMUs missing in {models}; building them there", file=sys.stderr)
        build.build_all(models, progress=None)
    progress = (lambda message: print(message, file=sys.stderr)) if args.verbose else None
    for scenario in scenarios:
        if scenario.outer_loop == "integral":
            if _analyze_integral(scenario, models, args, progress):
                return 1
            continue
        try:
            analysis = analyze_scenario(scenario, models, step_size=args.step, progress=progress)
        except SimulationError as error:
            print(f"cobot-fmi: error: {scenario.name}: {error}", file=sys.stderr)
            return 1
        report = write_report(analysis, args.out)
        prediction = analysis.prediction
        fmi = analysis.checks[1]
        print(f"{scenario.name}: wrote {report}; FMI (h = {args.step:g} s) max |dR - linear| = "
              f"{fmi.max_deviation:.3g} m, decay rate {fmi.fit.decay_rate:.4g} vs "
              f"{fmi.fit.design_decay_rate:.4g} 1/m designed; stable for Delta s < "
              f"{prediction.governing_limit:.3g} m ({prediction.governing_loop})")
    return 0


_SCENARIOS_HELP = ("a scenario name, 'all' (every built-in one), 'paper' (the path-following "
                   "ones), 'force' (the force-driven ones), or FILE.py:NAME")
_MODELS_HELP = "directory of the FMUs; missing or stale ones are built (default: models)"


BACKEND_HELP = ("pythonfmu: FMUs that run the Python core (default); native: plain C FMUs that "
                "need only libc and libm (for Modelica and system tools; same variables)")


def _add_run(sub):
    p = sub.add_parser("run", help="run scenarios and write CSV results and figures")
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO", help=_SCENARIOS_HELP)
    p.add_argument("--out", default="results", help="output directory (default: results)")
    p.add_argument("--engine", choices=("fmi", "reference"), default="fmi",
                   help="fmi: co-simulate the FMUs with the project's engine (default); "
                        "reference: the scipy reference simulator")
    p.add_argument("--models", default=None,
                   help="directory of the FMUs; missing or stale ones are built (default: models, "
                        "or models/native with --backend native)")
    p.add_argument("--backend", choices=("pythonfmu", "native"), default="pythonfmu",
                   help=BACKEND_HELP)
    p.add_argument("--step", type=seconds, default=0.001,
                   help="communication step of the co-simulation in s (default: 0.001)")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument("--no-figures", action="store_true", help="write CSV only")
    p.set_defaults(func=command_run)


def _add_systems(sub):
    p = sub.add_parser("run-system", help="run a system described in a TOML file")
    p.add_argument("system", metavar="FILE.toml")
    p.add_argument("--models", default="models", help="directory of the FMUs (default: models)")
    p.add_argument("--out", default="results", help="output directory (default: results)")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=command_run_system)
    p = sub.add_parser("export-system", help="write scenarios as system descriptions (TOML)")
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO")
    p.add_argument("--out", default="scenarios", help="output directory (default: scenarios)")
    p.add_argument("--step", type=seconds, default=0.001, help="communication step in s")
    p.set_defaults(func=command_export_system)


def _add_ssp(sub):
    p = sub.add_parser("export-ssp", help="write scenarios as SSP 1.0 archives (SCENARIO.ssp)")
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO", help=_SCENARIOS_HELP)
    p.add_argument("--out", default="ssp", help="output directory (default: ssp)")
    p.add_argument("--models", default="models", help=_MODELS_HELP)
    p.add_argument("--step", type=seconds, default=0.001, help="communication step in s (default: 0.001)")
    p.set_defaults(func=command_export_ssp)
    p = sub.add_parser("run-ssp", help="run an SSP archive with fmpy's SSP simulator or libcosim")
    p.add_argument("ssp", metavar="FILE.ssp")
    p.add_argument("--engine", choices=("fmpy", "libcosim"), default="libcosim",
                   help="libcosim (libcosimpy, default) or fmpy's SSP simulator; both step all "
                        "FMUs in parallel (Jacobi), see docs/engine.md")
    p.add_argument("--step", type=seconds, default=None, help="communication step in s (default: the SSP's)")
    p.add_argument("--stop", type=seconds, default=None, help="stop time in s (default: the SSP's)")
    p.add_argument("--output-interval", type=seconds, default=0.01, help="recording interval in s (default 0.01)")
    p.add_argument("--out", default="results", help="output directory (default: results)")
    p.set_defaults(func=command_run_ssp)


def _analyze_integral(scenario, models, args, progress):
    """``analyze`` of a scenario with the integral outer loop (docs/integral.md): the
    python-control design, the decay-rate check and the ZOH stability limit predicted and
    bisected. Writes DIR/SCENARIO-analysis.md; returns 1 on a simulation error."""
    from .analysis.integral import analyze_integral_loop
    try:
        analysis = analyze_integral_loop(scenario, models, say=progress or (lambda text: None))
    except SimulationError as error:
        print(f"cobot-fmi: error: {scenario.name}: {error}", file=sys.stderr)
        return 1
    report = Path(args.out) / f"{scenario.name}-analysis.md"
    report.write_text("\n".join([f"# {scenario.name}: outer-loop analysis", ""] + analysis.lines())
                      + "\n", encoding="utf-8")
    bounds = analysis.measured_boundary
    measured = "not bracketed" if bounds is None else f"measured {bounds[0]:.4g} - {bounds[1]:.4g} m"
    print(f"{scenario.name}: wrote {report}; integral loop, decay rate {analysis.fitted_rate:.4g} "
          f"vs {analysis.design_rate:.4g} 1/m designed; stable for Delta s < "
          f"{analysis.predicted_limit:.4g} m predicted, {measured}")
    return 0


def _add_analyze(sub):
    p = sub.add_parser(
        "analyze", help="check the outer-loop design against simulations (python-control)",
        description="Design the outer loop with python-control, compare the reference simulator "
                    "and the FMU co-simulation with the linear prediction, and predict and measure "
                    "the effect of the communication step. Writes DIR/SCENARIO-analysis.md and PNG "
                    "figures.")
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO", help=_SCENARIOS_HELP)
    p.add_argument("--out", default="results", help="output directory (default: results)")
    p.add_argument("--models", default="models",
                   help="directory with the FMUs; built there if missing (default: models)")
    p.add_argument("--step", type=seconds, default=0.001,
                   help="communication step h (s) of the co-simulation (default: 0.001)")
    p.add_argument("--verbose", action="store_true", help="report progress on stderr")
    p.set_defaults(func=command_analyze)


def command_sweep(args):
    """``cobot-fmi sweep``: run or resume a study (failed cases are rows, not errors), or
    with ``--status DIR`` summarise one. Exit status: 0; 1 with ``--fail-on-failed`` when
    a case failed or timed out; 3 when cases were lost to the cluster (a rerun resumes)."""
    from .study import load_spec, run_study
    from .study.runner import EXIT_LOST
    if args.status is not None:
        from .study.storage import study_status
        if args.spec is not None or args.out is not None:
            raise CobotValueError("--status DIR summarises a study; give it without SPEC.toml and --out")
        print(study_status(args.status))
        return 0
    if args.spec is None or args.out is None:
        raise CobotValueError("sweep: expected SPEC.toml and --out DIR (or --status DIR)")
    if args.workers is not None and args.scheduler is not None:
        raise CobotValueError(f"--workers {args.workers} with --scheduler {args.scheduler}: the scheduler's "
                              f"cluster has its own workers; give one of them")
    if args.serial and (args.workers is not None or args.scheduler is not None):
        raise CobotValueError("--serial runs every case in this process; it takes neither --workers nor --scheduler")
    if args.workers is not None and args.workers < 1:
        raise CobotValueError(f"--workers {args.workers}: expected a number of local worker processes >= 1 "
                              f"(--serial runs without Dask)")
    spec = load_spec(args.spec)
    out = output_directory(args.out)
    outcome = run_study(spec, out, workers=args.workers, scheduler=args.scheduler, models=args.models,
                        retry_failed=args.retry_failed, progress=not args.quiet, report=not args.no_report,
                        serial=args.serial)
    counts = {}
    for verdict in outcome.table.column("verdict").to_pylist():
        counts[verdict] = counts.get(verdict, 0) + 1
    summary = ", ".join(f"{counts.get(v, 0)} {v}" for v in ("converged", "bounded", "diverged", "failed",
                                                            "timed out"))
    print(f"{spec.name}: {outcome.total} cases ({outcome.ran} run now, {outcome.skipped} resumed from "
          f"{out}) in {outcome.wall_time:.1f} s: {summary}; wrote {outcome.parquet}, {outcome.csv}"
          + ("" if args.no_report else f" and {out / 'REPORT.md'}"))
    if outcome.lost:
        print(f"cobot-fmi: sweep: {len(outcome.lost)} cases were lost (their worker died every time they "
              f"were sent out) and are not written; run the same command again to retry them", file=sys.stderr)
        return EXIT_LOST
    unfinished = counts.get("failed", 0) + counts.get("timed out", 0)
    if args.fail_on_failed and unfinished:
        print(f"cobot-fmi: sweep: {unfinished} cases failed or timed out (--fail-on-failed)", file=sys.stderr)
        return 1
    return 0


def _positive_count(text):
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number of workers, got {text!r}") from None


def _add_sweep(sub):
    p = sub.add_parser(
        "sweep", help="run a study: many co-simulations over scenario settings (Dask)",
        description="Run the cases of a study (a TOML file: base scenarios, grid and random axes "
                    "over their settings) on a local Dask cluster, an existing one (--scheduler) or "
                    "serially (--serial); stream one row per case to DIR/cases/*.parquet, export "
                    "DIR/results.parquet and DIR/results.csv, write DIR/REPORT.md. Rerunning the "
                    "same command resumes: finished cases are not run again. Exit status 0; 1 with "
                    "--fail-on-failed when a case failed or timed out; 2 on bad input; 3 when cases "
                    "were lost to the cluster (the scheduler, or a worker dying every time): rerun "
                    "to resume.")
    p.add_argument("spec", metavar="SPEC.toml", nargs="?", help="the study (see studies/ and docs/sweeps.md)")
    p.add_argument("--out", default=None, metavar="DIR", help="output directory")
    p.add_argument("--status", default=None, metavar="DIR",
                   help="summarise the study in DIR (running or finished) and exit")
    p.add_argument("--workers", type=_positive_count, default=None, metavar="N",
                   help="a local cluster of N single-threaded worker processes (default: one per core)")
    p.add_argument("--serial", action="store_true", help="run every case in this process, one after the "
                                                           "other, without Dask (for debugging)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="send the cases to the Dask scheduler at ADDRESS (tcp://HOST:PORT) instead of "
                        "starting a local cluster; its settings are left as they are")
    p.add_argument("--models", default=None, metavar="DIR",
                   help="FMU directory, built there before the cases are sent out if missing or "
                        "stale (default: OUT/models; native FMUs in its native/)")
    p.add_argument("--retry-failed", action="store_true",
                   help="run the failed and timed-out cases again when resuming")
    p.add_argument("--fail-on-failed", action="store_true",
                   help="exit with status 1 when any case failed or timed out (for CI)")
    p.add_argument("--no-report", action="store_true", help="write the tables only, no REPORT.md")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=command_sweep)


def build_parser():
    """The ``cobot-fmi`` argument parser with every sub-command."""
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
    p.add_argument("--platforms", default="host", metavar="host|all|LIST",
                   help="native: the binaries/ folders to build. host (default): this machine's, "
                        "with its C compiler; all: linux64 (glibc 2.17), win64, darwin64 "
                        "(x86_64 + arm64) and aarch64-linux, cross-compiled with zig "
                        "(pip install 'cobotfmi[cross]'); or a comma-separated LIST of these "
                        "folders and host")
    p.set_defaults(func=command_build)
    _add_run(sub)
    _add_systems(sub)
    _add_ssp(sub)
    _add_analyze(sub)
    _add_sweep(sub)
    return parser


def main(argv=None):
    """Run one sub-command; errors are messages with exit status 2.

    SIGINT and SIGTERM stop the command (a co-simulation at its next block of
    steps, keeping the rows recorded so far); the exit status is then 130 or
    143, and the message says what was kept. The handlers are installed before
    anything else is done, so a Ctrl-C during start-up (while a command imports
    what it needs) also ends with exit status 130 and one line, not a traceback.
    """
    command = None
    try:
        with interrupt.stop_on_signals():
            args = build_parser().parse_args(argv)
            command = args.command
            try:
                return args.func(args)
            except (CobotValueError, KeyError, FileNotFoundError, ValueError, RuntimeError, ImportError,
                    OSError) as error:
                message = error.args[0] if isinstance(error, KeyError) and error.args else error
                status = getattr(error, "exit_status", 2)  # a lost cluster: 3 (study.runner.ClusterLost)
                print(f"cobot-fmi: {'error' if status == 2 else command}: {message}", file=sys.stderr)
                return status
    except interrupt.Interrupted as stopped:
        print(f"cobot-fmi: {command or 'start-up'}: {stopped}", file=sys.stderr)
        return stopped.exit_status
    except KeyboardInterrupt:  # SIGINT under Python's own handler (before ours was installed)
        print(f"cobot-fmi: {command or 'start-up'}: interrupted by SIGINT", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
