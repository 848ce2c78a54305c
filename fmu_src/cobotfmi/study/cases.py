"""The cases of a study: grid points times random samples, with deterministic ids.

Each case is a base scenario and a dict of settings ([study.set], [group.set], the grid
point, the random draw, in that order). Random draw k of a group comes from
``numpy.random.default_rng(SeedSequence(seed, spawn_key=(crc32(group name), k)))``, axes drawn in sorted name
order: the draws do not depend on the other groups, on the order of the groups, or on
``samples`` (raising it adds cases and keeps the old ones), and every grid point sees the
same draws (common random numbers). The case id is a hash of the group, the scenario
reference, the settings (as canonical JSON: exact floats) and the tolerance; an
unchanged case has the same id in every run, which is what resuming relies on.
"""

import hashlib
import itertools
import json
import zlib
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from . import settings as study_settings


@dataclass(frozen=True)
class Case:
    """One co-simulation of a study.

    Attributes
    ----------
    case_id : str
        16 hex digits, from :func:`case_id`.
    index : int
        Position in the study (groups in order, grid points in order, then samples).
    group : str
    scenario : str
        The base scenario's reference (built-in name or FILE.py:NAME).
    settings : dict
        Setting name -> value.
    sample : int
        The random draw's number (0 without random axes).
    tolerance : float
        m, for the verdict.
    """

    case_id: str
    index: int
    group: str
    scenario: str
    settings: dict
    sample: int
    tolerance: float

    def as_dict(self):
        """Plain data, for sending to a worker."""
        return {"case_id": self.case_id, "index": self.index, "group": self.group,
                "scenario": self.scenario, "settings": dict(self.settings), "sample": self.sample,
                "tolerance": self.tolerance}


def canonical_json(value):
    """JSON with sorted keys and exact floats (``repr``), the text the case id hashes."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=True)


def case_id(group, scenario, settings, tolerance):
    """16 hex digits of SHA-256 over the case's defining data."""
    text = canonical_json({"group": group, "scenario": scenario, "settings": settings,
                           "tolerance": tolerance})
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def sample_rng(seed, group_name, sample):
    """The numpy Generator of random draw ``sample`` of a group."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(zlib.crc32(group_name.encode()), sample)))


def expand(spec):
    """Every case of a :class:`~cobotfmi.study.spec.StudySpec`, in study order."""
    cases = []
    for group in spec.groups:
        axes = list(group.grid)
        points = itertools.product(*(group.grid[a] for a in axes)) if axes else [()]
        draws = []
        for k in range(group.samples):
            rng = sample_rng(spec.seed, group.name, k)
            draws.append({a: group.random[a].draw(rng) for a in sorted(group.random)})
        for point in points:
            for k, draw in enumerate(draws):
                values = {**group.fixed, **dict(zip(axes, point)), **draw}
                cases.append(Case(case_id(group.name, group.scenario, values, spec.tolerance), len(cases),
                                  group.name, group.scenario, values, k, spec.tolerance))
    return cases


@lru_cache(maxsize=None)
def resolve_scenario(reference):
    """The base scenario: a built-in name or ``FILE.py:NAME`` (cached per process)."""
    if ".py" in reference:
        from ..architecture import load_architecture
        file, _, key = reference.partition(":")
        _, module = load_architecture(file)
        scenarios = getattr(module, "SCENARIOS", {})
        if key not in scenarios:
            raise KeyError(f"{file} defines no scenario {key!r}; it defines {sorted(scenarios)}")
        return scenarios[key]
    from ..scenarios import get_scenario
    return get_scenario(reference)


def case_scenario(base, settings):
    """The base scenario with a case's scenario settings applied (run settings left out)."""
    _, scenario_settings = study_settings.split(settings)
    return study_settings.apply(base, scenario_settings)
