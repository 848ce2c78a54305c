"""Shared fixtures: every declared cobot, random configurations and motions, the FMUs
built once, and every scenario simulated once (reference simulator and FMUs)."""

import math
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

from cobotfmi.architecture import load_architecture  # noqa: E402
from cobotfmi.cobots import JIB, SCOOTER, UNICYCLE  # noqa: E402
from cobotfmi.cosim import simulate_fmi  # noqa: E402
from cobotfmi.scenarios import SCENARIOS  # noqa: E402
from cobotfmi.simulate import simulate_reference  # noqa: E402

CART, CART_MODULE = load_architecture(EXAMPLES / "two_wheel_cart.py")

#: Every scenario the tests run: the built-in ones and the example cart's.
ALL_SCENARIOS = {**SCENARIOS, **CART_MODULE.SCENARIOS}

#: Every architecture the tests exercise, with a sampler of valid configurations.
ARCHITECTURES = {
    "unicycle": (UNICYCLE, lambda rng: rng.uniform(-3, 3, 2)),
    "jib": (JIB, lambda rng: _annulus(rng)),
    "scooter": (SCOOTER, lambda rng: np.array([*rng.uniform(-3, 3, 2), rng.uniform(-math.pi, math.pi)])),
    "two-wheel-cart": (CART, lambda rng: np.array([*rng.uniform(-3, 3, 2), rng.uniform(-math.pi, math.pi)])),
}


def _annulus(rng):
    r, a = rng.uniform(0.4, 3.0), rng.uniform(-math.pi, math.pi)
    return np.array([r * math.cos(a), r * math.sin(a)])


def random_unit(rng, n):
    v = rng.normal(size=n)
    return v / np.linalg.norm(v)


def random_motion(rng, n):
    """A random unit tangent T and a curvature vector kN perpendicular to it."""
    T = random_unit(rng, n)
    k = rng.normal(size=n)
    return T, k - T * (T @ k)


@pytest.fixture(params=sorted(ARCHITECTURES), ids=sorted(ARCHITECTURES))
def cobot(request):
    """(name, architecture, kinematics with default parameters, configuration sampler)."""
    architecture, sampler = ARCHITECTURES[request.param]
    return request.param, architecture, architecture.kinematics(), sampler


@pytest.fixture
def rng():
    return np.random.default_rng(20010808)


@pytest.fixture(scope="session")
def models(tmp_path_factory):
    """Every FMU of the project (and of the example cart), built once per test run and
    shared by the run's workers (:mod:`shared_builds`)."""
    from cobotfmi.cobots import ARCHITECTURES
    from cobotfmi.fmi.build import build_all
    from shared_builds import shared_directory
    return shared_directory(tmp_path_factory, "models", lambda directory: build_all(
        directory, list(ARCHITECTURES.values()) + [CART], progress=None))


@pytest.fixture(scope="session")
def fmus(models):
    """The project's FMUs (the same session build as ``models``)."""
    return models


class SimulatedRuns(dict):
    """Scenario name -> result, simulated on first use and then shared, read-only."""

    def __init__(self, simulate):
        super().__init__()
        self._simulate = simulate

    def __missing__(self, name):
        result = self._simulate(ALL_SCENARIOS[name])
        data = getattr(result, "data", None)
        if isinstance(data, np.ndarray):
            data.flags.writeable = False  # shared by every test: no test may change it
        self[name] = result
        return result


@pytest.fixture(scope="session")
def reference_runs():
    """Every scenario on the reference simulator (default output grid), once per session."""
    return SimulatedRuns(simulate_reference)


@pytest.fixture(scope="session")
def fmu_runs(models):
    """Every scenario through the session's FMUs at h = 1 ms, once per session."""
    return SimulatedRuns(lambda scenario: simulate_fmi(scenario, models))
