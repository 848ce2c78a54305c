"""The paper's scenarios (section IV), with the parameters the paper leaves open fixed.

``SCENARIOS`` maps a name to a :class:`~cobotfmi.scenario.Scenario`:

``jib-line`` (Fig. 8)
    rho = 1; R(0) = (1.5, 0) heading +y; the line through the origin at 45 degrees;
    s_p(0) = R(0) . T_p, s_p'(0) = T(0) . T_p; the paper's speed ramp; 10 s.
``jib-circle`` (Fig. 9)
    as above, following the unit circle about the origin counter-clockwise from
    (1, 0); s_p(0) = 0, s_p'(0) = 1.
``scooter-helix`` (Figs. 10-12)
    l_i = 0.5 (cos 2 pi (i-1)/3, sin 2 pi (i-1)/3) m; R(0) = (1.5, 0, pi/2); all
    wheels heading +y (phi_i = pi/2, fixed frame); helix R_p(sigma) =
    (cos sigma, sin sigma, pi/2 + sigma), s_p = sqrt(2) sigma; s_p(0) = 0,
    s_p'(0) = T(0) . T_p(0); constant speed 1; 12 s.
``unicycle-spline``
    a closed C2 spline through six waypoints around an oval, started outside it
    heading +y, with a speed table; 15 s.

``FORCE_SCENARIOS`` holds the force-driven ones (``docs/force.md``):
``unicycle-free``, ``scooter-free`` (free mode under a constant force),
``unicycle-wall`` (the operator's hand, the wall x = 1 m) and ``jib-axis-wall``
(a circular wall r >= 0.3 m about the jib's boom axis).

``jib-line-slip`` and ``scooter-helix-slip`` are ``jib-line`` and ``scooter-helix``
started on their paths, heading along them (R(0) = R_p(0), T(0) = T_p(0); s_p(0) and
s_p'(0) = 1 from the defaults), with the integral outer loop (triple pole at -2 per
unit path length, nu = -8 z - 12 dR - 6 dR', ``docs/integral.md``) under a sideslip of
1 mrad (Scooter: +1, -1, +1 mrad), about the creep of a traction drive under load.

Every other scenario uses the paper's loop with a double outer-loop pole at -2 per
unit path length (nu = -4 dR - 4 dR').
"""

import math

from .cobots import JIB, SCOOTER, UNICYCLE
from .scenario import Scenario

SQRT_HALF = math.sqrt(0.5)

SCENARIOS = {}
#: The force-driven scenarios (kept apart from SCENARIOS: the speed-driven
#: machinery that iterates over SCENARIOS does not apply to them).
FORCE_SCENARIOS = {}


def _register(scenario):
    (FORCE_SCENARIOS if scenario.drive == "force" else SCENARIOS)[scenario.name] = scenario
    return scenario


_register(Scenario(
    name="jib-line",
    description="Jib cobot following a line at 45 degrees (paper Fig. 8).",
    architecture=JIB,
    parameters={"rho": 1.0},
    R0=[1.5, 0.0],
    T0=[0.0, 1.0],
    path={"type": "line", "point": [0.0, 0.0], "direction": [1.0, 1.0]},
    s_p0=1.5 * SQRT_HALF,
    s_p_prime0=SQRT_HALF,
    operator={"type": "ramp"},
    duration=10.0,
    figures=("plane",),
))

_register(Scenario(
    name="jib-circle",
    description="Jib cobot following the unit circle about the origin (paper Fig. 9).",
    architecture=JIB,
    parameters={"rho": 1.0},
    R0=[1.5, 0.0],
    T0=[0.0, 1.0],
    path={"type": "circle", "center": [0.0, 0.0], "radius": 1.0},
    s_p0=0.0,
    s_p_prime0=1.0,
    operator={"type": "ramp"},
    duration=10.0,
    figures=("plane",),
))

_register(Scenario(
    name="scooter-helix",
    description="Scooter following a helix in (x, y, theta) (paper Figs. 10-12).",
    architecture=SCOOTER,
    R0=[1.5, 0.0, math.pi / 2],
    phi0=[math.pi / 2] * 3,
    path={"type": "helix", "center": [0.0, 0.0, math.pi / 2], "radius": 1.0,
          "rise_per_radian": 1.0},
    s_p0=0.0,
    operator={"type": "constant", "speed": 1.0},
    duration=12.0,
    figures=("error", "task3d", "coupling"),
))

_register(Scenario(
    name="unicycle-spline",
    description="Unicycle following a closed spline through six waypoints, started off the path.",
    architecture=UNICYCLE,
    R0=[2.6, -1.0],
    T0=[0.0, 1.0],
    path={"type": "spline", "closed": True,
          "waypoints": [[2.0, 0.0], [1.0, 1.5], [-1.0, 1.5], [-2.0, 0.0], [-1.0, -1.5], [1.0, -1.5]]},
    operator={"type": "table", "times": [0.0, 3.0, 6.0, 10.0, 15.0],
              "speeds": [0.3, 1.0, 1.5, 0.8, 1.0]},
    duration=15.0,
    figures=("plane",),
))

# -- the integral outer loop under sideslip (docs/integral.md) -------------------------

#: sideslip (rad) of the slip scenarios: about the creep of a traction drive under load
SLIP = 1e-3

_register(Scenario(
    name="jib-line-slip",
    description="Jib cobot started on the line at 45 degrees, heading along it, following it "
                "with integral action while its CVT slips by 1 mrad.",
    architecture=JIB,
    parameters={"rho": 1.0},
    R0=[1.5 * SQRT_HALF, 1.5 * SQRT_HALF],
    T0=[SQRT_HALF, SQRT_HALF],
    path={"type": "line", "point": [0.0, 0.0], "direction": [1.0, 1.0]},
    outer_loop="integral",
    poles=(-2.0, -2.0, -2.0),
    plant_perturbation={"sideslip": SLIP},
    operator={"type": "ramp"},
    duration=10.0,
    figures=("plane",),
))

_register(Scenario(
    name="scooter-helix-slip",
    description="Scooter started on the helix, heading along it, following it with integral "
                "action while its wheels slip by +1, -1 and +1 mrad.",
    architecture=SCOOTER,
    R0=[1.0, 0.0, math.pi / 2],
    T0=[0.0, SQRT_HALF, SQRT_HALF],
    path={"type": "helix", "center": [0.0, 0.0, math.pi / 2], "radius": 1.0,
          "rise_per_radian": 1.0},
    s_p0=0.0,
    outer_loop="integral",
    poles=(-2.0, -2.0, -2.0),
    plant_perturbation={"sideslip": [SLIP, -SLIP, SLIP]},
    operator={"type": "constant", "speed": 1.0},
    duration=12.0,
    figures=("error", "task3d", "coupling"),
))

# -- force-driven cobots ----------------------------------------------------------------

#: the operator's hand of the wall scenarios: K_h (N/m), B_h (N s/m), F_max (N)
HAND = {"stiffness": 300.0, "damping": 30.0, "force_limit": 60.0}

_register(Scenario(
    name="unicycle-free",
    description="Unicycle in free mode under a constant force: the free body M R'' = F - b R'.",
    architecture=UNICYCLE,
    R0=[0.0, 0.0],
    T0=[1.0, 0.0],
    path=None,
    drive="force", mode="free", mass=50.0, damping=5.0, v_start=0.5,
    operator={"type": "force", "force": [0.0, 10.0]},
    duration=6.0,
    figures=("walls", "speed"),
))

_register(Scenario(
    name="scooter-free",
    description="Scooter as a planar rigid body in free mode under a constant force and torque.",
    architecture=SCOOTER,
    R0=[0.0, 0.0, 0.0],
    T0=[1.0, 0.0, 0.0],
    path=None,
    drive="force", mode="free", mass=50.0, rotational_inertia=5.0, damping=0.0, v_start=0.5,
    operator={"type": "force", "force": [5.0, 10.0, 1.0]},
    duration=4.0,
    figures=("walls", "speed"),
))

_register(Scenario(
    name="unicycle-wall",
    description="Unicycle pulled by the operator's hand into the virtual wall x = 1 m, along "
                "it, and back into the free region.",
    architecture=UNICYCLE,
    R0=[0.0, 0.0],
    T0=[1.0, 0.0],
    path=None,
    drive="force", mode="walls", mass=50.0, damping=5.0, v_start=0.0,
    steering_rate_limit=3.0,
    walls=[{"type": "line", "point": [1.0, 0.0], "direction": [0.0, 1.0], "free_side": "left"}],
    operator={"type": "hand", "times": [0.0, 3.0, 6.0, 8.0],
              "waypoints": [[0.0, 0.0], [1.5, 1.0], [1.5, 1.0], [0.5, 1.5]], **HAND},
    duration=10.0,
    figures=("walls", "speed"),
))

_register(Scenario(
    name="jib-axis-wall",
    description="Jib pulled straight across its boom axis: a circular wall r >= 0.3 m keeps "
                "it off the singularity r = 0.",
    architecture=JIB,
    parameters={"rho": 1.0},
    R0=[0.8, 0.0],
    T0=[0.0, 1.0],
    path=None,
    drive="force", mode="walls", mass=20.0, damping=2.0, v_start=0.0,
    # a curved wall needs the law's trigger distance a_s/|p_fast| well inside its radius
    # (0.1 m against 0.3 m; with the default -2 the jib crosses by 43 mm, docs/force.md)
    poles=(-10.0, -10.0),
    walls=[{"type": "circle", "center": [0.0, 0.0], "radius": 0.3, "free_side": "right"}],
    operator={"type": "hand", "times": [0.0, 4.0], "waypoints": [[0.8, 0.0], [-0.8, 0.1]],
              **HAND},
    duration=8.0,
    figures=("walls", "speed"),
))

#: The scenarios of the paper itself (Figs. 8-12).
PAPER_SCENARIOS = ("jib-line", "jib-circle", "scooter-helix")


def get_scenario(name):
    """The built-in scenario called ``name``."""
    try:
        return SCENARIOS[name] if name in SCENARIOS else FORCE_SCENARIOS[name]
    except KeyError:
        raise KeyError(f"unknown scenario {name!r}; expected one of "
                       f"{sorted(SCENARIOS) + sorted(FORCE_SCENARIOS)}") from None
