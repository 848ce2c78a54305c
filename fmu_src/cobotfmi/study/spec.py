"""A study described as data: TOML parsing and validation, before anything runs.

Schema (``studies/*.toml``)::

    [study]
    name = "robustness"          # optional, default: the file's stem
    description = "..."          # optional
    seed = 2001                  # random samples' seed, integer >= 0 (default 0)
    tolerance = 0.001            # m: a case converges when it ends within this of its path

    [study.set]                  # settings of every case (optional)
    backend = "native"

    [[group]]                    # one or more groups: a base scenario and its axes
    name = "jib"                 # unique; default: the scenario's name
    scenario = "jib-line"        # a built-in scenario, or FILE.py:NAME (relative to this file)
    samples = 100                # random samples per grid point (with [group.random] only)

    [group.set]                  # settings of this group's cases (override [study.set])
    duration = 8.0

    [group.grid]                 # grid axes: every combination of the listed values
    step_size = [0.001, 0.01]
    poles = [[-2, -2], [-4, -4]]

    [group.random]               # random axes, drawn per sample
    "parameters.rho" = { distribution = "uniform", low = 0.9, high = 1.1 }
    "plant_perturbation.sensor_noise_R" = { distribution = "loguniform", low = 1e-5, high = 1e-2 }
    "heading" = { distribution = "normal", mean = 1.57, std = 0.1 }
    "step_size" = { distribution = "normal", mean = 1e-3, std = 1e-4, low = 5e-4 }  # clipped
    "plant_perturbation.sideslip" = { distribution = "signed_loguniform", low = 1e-5, high = 0.035 }

Setting names are those of :mod:`cobotfmi.study.settings`. A group's cases are the grid's
points times ``samples`` random draws (one case per grid point without random axes).

Everything is checked by :func:`load_spec` before any case runs: unknown keys and
setting names, empty or non-list grid axes, a setting given twice in a group, bad
distributions (unknown name, missing or extra parameters, low >= high, std <= 0,
loguniform bounds <= 0, non-finite numbers), ``samples`` missing, < 1 or without random
axes, a grid axis whose values are of different kinds (``["1.3", 1.3]``) or that lists a
value twice, and every axis value on its own applied to the base scenario and built
(:meth:`~cobotfmi.scenario.Scenario.build`); a random axis at the ends of its support
(:meth:`Distribution.support_ends`: a normal one, unbounded, at mean +- 10 std unless
it is clipped with ``low`` and/or ``high``). Each error names the offending entry.
"""

import hashlib
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.errors import CobotValueError
from . import settings as study_settings

#: Distributions of random axes and their parameters.
DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "loguniform": ("low", "high"),
                 "signed_loguniform": ("low", "high")}
STUDY_KEYS = ("name", "description", "seed", "tolerance", "set")
GROUP_KEYS = ("name", "scenario", "samples", "set", "grid", "random")
#: Optional parameters of a distribution: a normal axis may be clipped into [low, high].
OPTIONAL_PARAMETERS = {"normal": ("low", "high")}
#: An unclipped normal axis is checked at mean +- this many standard deviations (a draw
#: beyond has a probability below 2e-23).
NORMAL_CHECK_STDS = 10.0
#: Default tolerance of "converged" (m): 1 mm.
DEFAULT_TOLERANCE = 1e-3


class SpecError(CobotValueError):
    """A study specification that cannot run; the message names the offending entry."""


@dataclass(frozen=True)
class Distribution:
    """A random axis: ``kind`` in :data:`DISTRIBUTIONS` with its parameters; a normal
    axis may be clipped into ``clip`` = (low, high) (either may be None: unbounded)."""

    kind: str
    parameters: tuple
    clip: tuple = (None, None)

    def draw(self, rng):
        """One value (float) drawn with the numpy Generator ``rng``."""
        a, b = self.parameters
        if self.kind == "uniform":
            return float(rng.uniform(a, b))
        if self.kind == "normal":
            low, high = self.clip
            value = float(rng.normal(a, b))
            value = value if low is None else max(low, value)
            return value if high is None else min(high, value)
        magnitude = float(math.exp(rng.uniform(math.log(a), math.log(b))))
        if self.kind == "signed_loguniform":
            return magnitude if rng.uniform() < 0.5 else -magnitude
        return magnitude

    def typical(self):
        """A value inside the distribution (for checking it before the study runs)."""
        a, b = self.parameters
        return a if self.kind == "normal" else (a + b) / 2 if self.kind == "uniform" else math.sqrt(a * b)

    def support_ends(self):
        """(label, value) of the ends of the values this axis can draw, checked before the
        study runs: low and high (and -low, -high with a random sign); for a normal axis
        its clip bounds, or mean -+ :data:`NORMAL_CHECK_STDS` std where it is not clipped."""
        a, b = self.parameters
        if self.kind == "normal":
            low, high = self.clip
            k = NORMAL_CHECK_STDS
            return [("low" if low is not None else f"mean - {k:g} std", low if low is not None else a - k * b),
                    ("high" if high is not None else f"mean + {k:g} std", high if high is not None else a + k * b)]
        ends = [("low", a), ("high", b)]
        if self.kind == "signed_loguniform":
            ends += [("-low", -a), ("-high", -b)]
        return ends


@dataclass
class Group:
    """A base scenario and its axes.

    Attributes
    ----------
    name : str
    scenario : str
        The scenario reference as written (a built-in name or FILE.py:NAME, the file
        made absolute).
    fixed : dict
        Setting name -> value for every case ([study.set] then [group.set]).
    grid : dict
        Setting name -> list of values.
    random : dict
        Setting name -> :class:`Distribution`.
    samples : int
        Random draws per grid point (1 without random axes).
    """

    name: str
    scenario: str
    fixed: dict = field(default_factory=dict)
    grid: dict = field(default_factory=dict)
    random: dict = field(default_factory=dict)
    samples: int = 1

    @property
    def size(self):
        """Number of cases."""
        return math.prod(len(v) for v in self.grid.values()) * self.samples


@dataclass
class StudySpec:
    """A whole study: its groups, seed and tolerance (see the module docstring)."""

    name: str
    groups: list
    seed: int = 0
    tolerance: float = DEFAULT_TOLERANCE
    description: str = ""
    source: Path | None = None
    digest: str = ""

    @property
    def size(self):
        return sum(g.size for g in self.groups)

    def axis_names(self):
        """Names of every grid and random axis over all groups, in order of appearance."""
        names = []
        for group in self.groups:
            names += [n for n in list(group.grid) + list(group.random) if n not in names]
        return names

    def setting_names(self):
        """Every setting name over all groups (fixed and axes), in order of appearance."""
        names = []
        for group in self.groups:
            names += [n for n in list(group.fixed) + list(group.grid) + list(group.random) if n not in names]
        return names


def load_spec(path):
    """Read and check a study file (TOML).

    Raises
    ------
    SpecError
        Naming the file and the offending entry.
    FileNotFoundError
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as error:
        raise SpecError(f"{path}: not valid TOML: {error}") from None
    return parse_spec(data, name=path.stem, base_dir=path.parent, source=path)


def parse_spec(data, name="study", base_dir=None, source=None):
    """Check a study given as a dict (the TOML's structure) and return a :class:`StudySpec`."""
    where = str(source) if source is not None else name
    if not isinstance(data, dict):
        raise SpecError(f"{where}: expected a table with [study] and [[group]] entries")
    _no_unknown(data, ("study", "group"), where)
    study = data.get("study", {})
    if not isinstance(study, dict):
        raise SpecError(f"{where}: [study] must be a table")
    _no_unknown(study, STUDY_KEYS, f"{where}: [study]")
    seed = study.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SpecError(f"{where}: [study] seed = {seed!r}: expected an integer >= 0")
    tolerance = study.get("tolerance", DEFAULT_TOLERANCE)
    if isinstance(tolerance, bool) or not isinstance(tolerance, (int, float)) or not (
            math.isfinite(tolerance) and tolerance > 0):
        raise SpecError(f"{where}: [study] tolerance = {tolerance!r}: expected a distance in m, finite and > 0")
    common = _table(study.get("set", {}), f"{where}: [study.set]")
    groups_data = data.get("group")
    if not isinstance(groups_data, list) or not groups_data:
        raise SpecError(f"{where}: no [[group]]: a study needs at least one group (a base scenario "
                        f"and its axes)")
    groups = []
    for index, entry in enumerate(groups_data, start=1):
        group = _group(entry, index, common, where, base_dir)
        if any(g.name == group.name for g in groups):
            raise SpecError(f"{where}: two groups are called {group.name!r}; give each a unique name")
        groups.append(group)
    return StudySpec(name=str(study.get("name", name)), groups=groups, seed=seed, tolerance=float(tolerance),
                     description=str(study.get("description", "")), source=source, digest=spec_digest(data))


def spec_digest(data):
    """16 hex digits of SHA-256 over the study's data as canonical JSON (the TOML's content,
    not its layout or comments): the ``spec_hash`` of every row it produced."""
    from .cases import canonical_json
    return hashlib.sha256(canonical_json(data).encode()).hexdigest()[:16]


def _no_unknown(table, allowed, where):
    unknown = [key for key in table if key not in allowed]
    if unknown:
        raise SpecError(f"{where}: unknown entr{'y' if len(unknown) == 1 else 'ies'} "
                        f"{', '.join(repr(k) for k in unknown)}; expected {', '.join(allowed)}")


def _table(value, where):
    if not isinstance(value, dict):
        raise SpecError(f"{where}: expected a table of settings")
    return dict(value)


def _group(entry, index, common, where, base_dir):
    if not isinstance(entry, dict):
        raise SpecError(f"{where}: [[group]] number {index} is not a table")
    _no_unknown(entry, GROUP_KEYS, f"{where}: [[group]] number {index}")
    reference = entry.get("scenario")
    if not isinstance(reference, str) or not reference:
        raise SpecError(f"{where}: [[group]] number {index}: 'scenario' is missing; expected a built-in "
                        f"scenario name or FILE.py:NAME")
    if ".py" in reference and base_dir is not None:
        file, colon, key = reference.partition(":")
        if not Path(file).is_absolute():
            reference = str((Path(base_dir) / file).resolve()) + colon + key
    from .cases import resolve_scenario
    try:
        base = resolve_scenario(reference)
    except (KeyError, CobotValueError, FileNotFoundError, ImportError) as error:
        message = error.args[0] if isinstance(error, KeyError) and error.args else error
        raise SpecError(f"{where}: [[group]] number {index}: scenario {reference!r}: {message}") from None
    name = entry.get("name", base.name)
    if not isinstance(name, str) or not name:
        raise SpecError(f"{where}: [[group]] number {index}: name = {name!r}: expected a non-empty string")
    here = f"{where}: group {name!r}"
    fixed = {**common, **_table(entry.get("set", {}), f"{here}: [group.set]")}
    grid = _table(entry.get("grid", {}), f"{here}: [group.grid]")
    random = _table(entry.get("random", {}), f"{here}: [group.random]")
    for axis, values in grid.items():
        if not isinstance(values, list):
            raise SpecError(f"{here}: grid axis {axis!r} = {values!r}: expected a list of values")
        if not values:
            raise SpecError(f"{here}: grid axis {axis!r} is empty; expected at least one value")
        kinds = list(dict.fromkeys(study_settings._kind(v) for v in values))
        if len(kinds) > 1:
            raise SpecError(f"{here}: grid axis {axis!r} = {values!r} mixes {' and '.join(map(str, kinds))}; "
                            f"expected values of one kind (a number written as text is another case "
                            f"id for the same simulation)")
        twice = [v for k, v in enumerate(values) if v in values[:k]]
        if twice:
            raise SpecError(f"{here}: grid axis {axis!r} lists {twice[0]!r} twice; expected each value once")
    distributions = {axis: _distribution(spec, f"{here}: random axis {axis!r}") for axis, spec in random.items()}
    samples = entry.get("samples")
    if distributions:
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise SpecError(f"{here}: samples = {samples!r}: random axes need 'samples', an integer >= 1 "
                            f"(random draws per grid point)")
    elif samples is not None:
        raise SpecError(f"{here}: samples = {samples!r} but the group has no [group.random] axes")
    group_names = [n for n in grid if n in random]
    group_names += [n for n in entry.get("set", {}) if n in grid or n in random]
    if group_names:
        raise SpecError(f"{here}: setting {group_names[0]!r} is given twice (set, grid or random); give "
                        f"each setting once")
    for setting in fixed:
        try:
            study_settings.check_name(setting, base)
        except CobotValueError as error:
            raise SpecError(f"{here}: [study.set] / [group.set]: {error}") from None
    try:  # the axes are checked against the base scenario with the fixed settings applied
        from .cases import case_scenario
        fixed_base = case_scenario(base, {k: v for k, v in fixed.items() if k not in ("damping", "natural_rate")})
    except (CobotValueError, ValueError, TypeError, KeyError) as error:
        raise SpecError(f"{here}: [group.set]: {error}") from None
    for section, names in (("grid", grid), ("random", random)):
        for setting in names:
            try:
                study_settings.check_name(setting, fixed_base)
            except CobotValueError as error:
                raise SpecError(f"{here}: {section}: {error}") from None
    try:
        study_settings.check_combination(list(fixed) + list(grid) + list(random), here)
    except CobotValueError as error:
        raise SpecError(str(error)) from None
    group = Group(name=name, scenario=reference, fixed=fixed, grid=grid, random=distributions,
                  samples=samples if distributions else 1)
    _trial_builds(group, base, here)
    return group


def _distribution(spec, where):
    if not isinstance(spec, dict):
        raise SpecError(f"{where} = {spec!r}: expected a table such as {{ distribution = \"uniform\", "
                        f"low = 0, high = 1 }}")
    kind = spec.get("distribution")
    if kind not in DISTRIBUTIONS:
        raise SpecError(f"{where}: distribution = {kind!r}: expected one of {', '.join(DISTRIBUTIONS)}")
    names = DISTRIBUTIONS[kind]
    optional = OPTIONAL_PARAMETERS.get(kind, ())
    _no_unknown(spec, ("distribution",) + names + optional, f"{where} ({kind})")
    values = []
    for key in names + tuple(k for k in optional if k in spec):
        value = spec.get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise SpecError(f"{where} ({kind}): {key} = {value!r}: expected a finite number")
        values.append(float(value))
    a, b = values[:2]
    clip = (float(spec["low"]) if "low" in spec else None, float(spec["high"]) if "high" in spec else None) \
        if optional else (None, None)
    if clip[0] is not None and clip[1] is not None and not clip[0] < clip[1]:
        raise SpecError(f"{where} ({kind}): low = {clip[0]!r} must be below high = {clip[1]!r}")
    if kind in ("uniform", "loguniform", "signed_loguniform") and not a < b:
        raise SpecError(f"{where} ({kind}): low = {a!r} must be below high = {b!r}")
    if kind in ("loguniform", "signed_loguniform") and not a > 0:
        raise SpecError(f"{where} ({kind}): low = {a!r} must be > 0")
    if kind == "normal" and not b > 0:
        raise SpecError(f"{where} (normal): std = {b!r} must be > 0")
    return Distribution(kind, (a, b), clip)


def _trial_builds(group, base, here):
    """Apply the fixed settings, then each axis value alone, and build the scenario."""
    from .cases import case_scenario
    trials = [("[group.set]", {})]
    trials += [(f"grid axis {axis!r} = {value!r}", {axis: value}) for axis, values in group.grid.items()
               for value in values]
    trials += [(f"random axis {axis!r} ({d.kind} {d.parameters})", {axis: d.typical()})
               for axis, d in group.random.items()]
    trials += [(f"random axis {axis!r} ({d.kind} {d.parameters}) can draw {value!r} ({label})", {axis: value},
                "; clip the draws with low = ... and high = ... (a draw outside is set to the bound)"
                if d.kind == "normal" else "; give low and high inside the valid range")
               for axis, d in group.random.items() for label, value in d.support_ends()]
    for trial in trials:
        label, extra, hint = trial if len(trial) == 3 else (*trial, "")
        settings = {**group.fixed, **extra}
        names = set(settings)
        if "damping" in names or "natural_rate" in names:  # checked as a pair
            settings = {**{"damping": 1.0, "natural_rate": 1.0}, **settings}
            for axis in ("damping", "natural_rate"):
                if axis in group.grid and axis not in settings:
                    settings[axis] = group.grid[axis][0]
        try:
            study_settings.split(settings)
            scenario = case_scenario(base, settings)
            with np.errstate(all="ignore"):
                scenario.build()
        except (CobotValueError, ValueError, TypeError, KeyError) as error:
            message = error.args[0] if isinstance(error, KeyError) and error.args else error
            raise SpecError(f"{here}: {label}: {message}{hint}") from None
