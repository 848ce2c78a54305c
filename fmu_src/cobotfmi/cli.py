"""The ``cobot-fmi`` command line.

Sub-commands
------------
list                 the scenarios and cobots that are built in
run SCENARIO ...     run scenarios (names, ``all``, or ``FILE.py:NAME`` for a scenario
                     declared in a file of your own) and write CSV results and figures
"""

import argparse
import sys
from pathlib import Path

from .core.errors import CobotValueError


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


def command_run(args):
    from .plots import scenario_figures
    from .simulate import simulate_reference

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for scenario in resolve_scenarios(args.scenarios):
        built = scenario.build()
        result = simulate_reference(scenario)
        csv = result.write_csv(out / f"{scenario.name}.csv")
        figures = [] if args.no_figures else scenario_figures(built, result, out)
        distance = result["path_distance"]
        print(f"{scenario.name}: {result.engine} engine, {result.time[-1]:g} s simulated in "
              f"{result.wall_time:.2f} s; path distance {distance[0]:.3g} -> {distance[-1]:.3g}; "
              f"wrote {csv}" + (f" and {len(figures)} figures" if figures else ""))
    return 0


def build_parser():
    parser = argparse.ArgumentParser(
        prog="cobot-fmi",
        description="Cobot path-following control (Gillespie, Colgate & Peshkin 2001) as FMI components.")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("list", help="list the built-in scenarios and cobots")
    p.set_defaults(func=command_list)
    p = sub.add_parser("run", help="run scenarios and write CSV results and figures")
    p.add_argument("scenarios", nargs="+", metavar="SCENARIO",
                   help="a scenario name, 'all', or FILE.py:NAME")
    p.add_argument("--out", default="results", help="output directory (default: results)")
    p.add_argument("--no-figures", action="store_true", help="write CSV only")
    p.set_defaults(func=command_run)
    return parser


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (CobotValueError, KeyError, FileNotFoundError) as error:
        message = error.args[0] if isinstance(error, KeyError) and error.args else error
        print(f"cobot-fmi: error: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
