"""The one mapping between a scenario's settings and the parameters of its FMUs.

A scenario is declared with a path specification, outer-loop poles, an operator
specification, architecture parameter values and start values. The FMUs receive the
same information as flat parameter dictionaries (one per role: plant, controller,
operator). This module holds both directions and the builders that turn either form
into the core objects:

settings -> FMU parameters
    :func:`plant_parameters`, :func:`controller_parameters`, :func:`operator_parameters`
    (used by :mod:`cobotfmi.cosim` to write the system description).
FMU parameters -> settings
    :func:`plant_start`, :func:`plant_disturbance`, :func:`plant_perturbation_of`,
    :func:`controller_settings`, :func:`controller_start`,
    :func:`operator_spec`, :func:`path_spec` (used by the FMU slaves).
settings -> core objects
    :func:`steering_controller` and :func:`operator_model` (used by
    :meth:`cobotfmi.scenario.Scenario.build` and by the FMU slaves).

Force-driven cobots (``docs/force.md``) add the plant's drive
(:class:`DriveSettings`: :func:`drive_parameters`, :func:`drive_settings`), the
controller's mode and walls (fields of :class:`ControllerSettings`; the text grammar
of the ``walls`` String parameter: :func:`format_walls`, :func:`parse_walls`; read back
and checked by :func:`mode_settings`; built by :func:`mode_steering`) and the
operator's force profiles and hand model (:func:`operator_parameters`,
:func:`operator_spec`, :func:`operator_model`). A scenario that leaves them at their
defaults gets exactly the parameters it got before.

Numpy only, relative imports only: it travels into every FMU with the rest of core.
"""

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from .controller import OUTER_LOOPS, PathFollowingLaw, check_outer_loop
from .errors import CobotValueError
from .components import ModeSteeringComponent
from .force import FreeModeLaw, check_nonnegative, check_positive, task_inertia
from .loop import SteeringLaw
from .operator import make_force_profile, make_operator
from .paths import make_path
from .perturbation import PlantDisturbance, PlantPerturbation, SensorNoise
from .walls import WallModes, make_walls

PATH_TYPES = ("line", "circle", "helix", "spline")
PROFILES = ("constant", "ramp", "table")
#: operator profiles that give a force (N, or N m for an angle coordinate)
FORCE_PROFILES = ("force", "force_table", "hand")
#: how the plant is driven: the operator sets its speed, or applies a force
DRIVES = ("speed", "force")
#: what the controller commands: follow the path, move as a free body, free with walls
MODES = ("path", "free", "walls")
#: the side of a wall, along its direction of increasing s, that is free
FREE_SIDES = ("left", "right")
#: the Operator FMU's force vector length (entries beyond ``dimension`` are 0)
OPERATOR_FORCE_SIZE = 6
#: operator ramp specification key -> Operator FMU parameter
RAMP_PARAMETERS = {"low": "ramp_low", "high": "ramp_high", "peak_time": "ramp_peak_time",
                   "end_time": "ramp_end_time"}
#: the path frame's axes each curved path type accepts
PATH_AXES = {"circle": (1, 2), "helix": (1, 2, 3)}
#: names of the Controller FMU's parameters besides the architecture's and the path's
CONTROLLER_OPTIONS = ("pole_1_real", "pole_1_imag", "pole_2_real", "pole_2_imag",
                      "s_p_start_closest", "s_p_start", "s_p_prime_start_from_tangent",
                      "s_p_prime_start", "agreement_gain", "steering_rate_limit",
                      "singularity_threshold")
#: names of the Controller FMU's outer-loop parameters (written only for the integral loop,
#: so that a paper-loop controller gets exactly the parameters it always got)
OUTER_LOOP_PARAMETERS = ("outer_loop", "pole_3_real", "pole_3_imag")
#: names of the Controller FMU's path parameters
PATH_PARAMETERS = ("path_type", "path_point", "path_direction", "path_center", "path_radius",
                   "path_rise_per_radian", "path_axis1", "path_axis2", "path_axis3",
                   "path_waypoints", "path_closed")
#: names of the Operator FMU's parameters
OPERATOR_PARAMETERS = ("profile", "speed", *RAMP_PARAMETERS.values(), "table_times",
                       "table_speeds", "dimension", "force", "table_forces", "hand_stiffness",
                       "hand_damping", "hand_force_limit", "hand_times", "hand_waypoints")
#: hand model specification key -> Operator FMU parameter
HAND_PARAMETERS = {"stiffness": "hand_stiffness", "damping": "hand_damping",
                   "force_limit": "hand_force_limit"}
#: names of the Cobot FMU's drive parameters (force-driven plants)
DRIVE_PARAMETERS = ("drive", "mass", "rotational_inertia", "damping", "v_start")
#: names of the Controller FMU's mode parameters (free mode and walls)
MODE_PARAMETERS = ("mode", "mass", "rotational_inertia", "damping", "caster_speed", "walls",
                   "wall_release_force")


# -- text forms of list-valued String parameters ---------------------------------------

def parse_numbers(text, what):
    """Numbers separated by spaces or commas, e.g. ``"0, 3, 6"``."""
    try:
        return [float(x) for x in text.replace(",", " ").split()]
    except ValueError:
        raise CobotValueError(
            f"{what} must be numbers separated by spaces or commas, got {text!r}") from None


def parse_points(text, dimension, what):
    """Points separated by semicolons, coordinates by spaces or commas:
    ``"2 0; 1 1.5; -1 1.5"``."""
    points = [parse_numbers(part, what) for part in text.split(";") if part.strip()]
    bad = [i + 1 for i, p in enumerate(points) if len(p) != dimension]
    if bad:
        raise CobotValueError(
            f"{what}: point(s) {bad} do not have {dimension} coordinates; expected "
            f"'x y; x y; ...' with {dimension} numbers per point")
    return points


def format_points(points):
    """The text form of points read by :func:`parse_points` (exact float round trip)."""
    return "; ".join(" ".join(repr(float(x)) for x in p) for p in points)


def format_numbers(values):
    """The text form of numbers read by :func:`parse_numbers` (exact float round trip)."""
    return " ".join(repr(float(x)) for x in values)


def _floats(values):
    return [float(x) for x in values]


# -- architecture and plant ------------------------------------------------------------

def architecture_parameters(kinematics):
    """Every architecture parameter of a cobot (defaults filled in), name -> value."""
    return dict(zip(kinematics.parameter_names, kinematics.parameters))


def plant_parameters(architecture_values, R0, phi0, drive=None, perturbation=None):
    """The Cobot (plant) FMU's parameters: architecture values, R(0) and phi(0), for a
    force-driven plant its drive parameters, and the plant perturbation's.

    Parameters
    ----------
    architecture_values : dict
        From :func:`architecture_parameters` (the nominal, controller's, values).
    R0 : array_like, shape (n,)
        Initial configuration (task units).
    phi0 : array_like, shape (p,)
        Initial steering angles (rad).
    drive : DriveSettings, optional
        Written (:func:`drive_parameters`) only for ``drive.drive == "force"``: a
        speed-driven plant gets exactly the parameters it always got.
    perturbation : PlantPerturbation, optional
        Its ``parameters`` replace the nominal architecture values (geometry error);
        its sideslip and sensor noise add :func:`perturbation_parameters`. None or a
        zero perturbation: exactly the nominal plant's parameters.
    """
    values = dict(architecture_values)
    if perturbation is not None:
        values.update(perturbation.parameters)
    params = {**values, "R_start": _floats(R0), "phi_start": _floats(phi0)}
    if drive is not None and drive.drive != "speed":
        params.update(drive_parameters(drive))
    if perturbation is not None:
        params.update(perturbation_parameters(perturbation))
    return params


#: the Cobot FMU's perturbation parameters, besides the architecture's
PERTURBATION_PARAMETERS = ("sideslip", "noise_R", "noise_phi", "noise_seed", "creep_stiffness")


def perturbation_parameters(perturbation):
    """The Cobot FMU's ``sideslip[i]`` (rad), ``noise_R[k]`` (task units),
    ``noise_phi[i]`` (rad) and ``noise_seed`` for a
    :class:`~cobotfmi.core.perturbation.PlantPerturbation`; only those it sets (an
    unperturbed plant's parameters stay as they were)."""
    params = {}
    if perturbation.sideslip is not None:
        params["sideslip"] = _floats(perturbation.sideslip)
    noise = perturbation.sensor_noise
    if noise is not None:
        params["noise_R"] = _floats(noise.R)
        params["noise_phi"] = _floats(noise.phi)
        params["noise_seed"] = int(noise.seed)
    if perturbation.creep_stiffness is not None:
        params["creep_stiffness"] = _floats(perturbation.creep_stiffness)
    return params


def plant_perturbation_of(parameters, nominal_values):
    """The :class:`~cobotfmi.core.perturbation.PlantPerturbation` the Cobot FMU's
    parameters describe against the controller's nominal architecture values (the
    inverse of :func:`plant_parameters`; parameters left out are unperturbed)."""
    geometry = {name: float(parameters[name]) for name, value in nominal_values.items()
                if name in parameters and float(parameters[name]) != float(value)}
    disturbance = plant_disturbance(parameters)
    if disturbance is None:
        return PlantPerturbation(geometry)
    sideslip = None if disturbance.sideslip is None else tuple(float(x) for x in disturbance.sideslip)
    creep = (None if disturbance.creep_stiffness is None
             else tuple(float(x) for x in disturbance.creep_stiffness))
    return PlantPerturbation(geometry, sideslip, disturbance.sensor_noise, creep)


def plant_disturbance(parameters):
    """The run-time :class:`~cobotfmi.core.perturbation.PlantDisturbance` of the Cobot
    FMU's perturbation parameters (sideslip, noise_R, noise_phi, noise_seed,
    creep_stiffness), or None
    when they leave the plant's motion and sensors nominal (all zero or absent).

    Raises
    ------
    CobotValueError
        A sideslip that is not finite or not below pi/2 in size, a standard deviation
        that is negative or not finite, a negative seed.
    """
    from .perturbation import SIDESLIP_LIMIT
    sideslip = parameters.get("sideslip")
    if sideslip is not None:
        sideslip = tuple(float(x) for x in sideslip)
        for i, delta in enumerate(sideslip, start=1):
            if not abs(delta) < SIDESLIP_LIMIT:
                raise CobotValueError(f"sideslip[{i}] = {delta} rad; expected a finite angle "
                                      f"with |sideslip| < pi/2")
        if not any(sideslip):
            sideslip = None
    noise = None
    sigma_R = tuple(float(x) for x in parameters.get("noise_R", ()))
    sigma_phi = tuple(float(x) for x in parameters.get("noise_phi", ()))
    for name, values in (("noise_R", sigma_R), ("noise_phi", sigma_phi)):
        for k, sigma in enumerate(values, start=1):
            if not (sigma >= 0.0 and math.isfinite(sigma)):
                raise CobotValueError(f"{name}[{k}] = {sigma}; expected a finite standard "
                                      f"deviation >= 0")
    if any(sigma_R) or any(sigma_phi):
        seed = int(parameters.get("noise_seed", 0))
        if seed < 0:
            raise CobotValueError(f"noise_seed = {seed}; expected an integer >= 0")
        noise = SensorNoise(sigma_R, sigma_phi, seed)
    creep = None
    if parameters.get("creep_stiffness") is not None:
        creep = tuple(float(x) for x in parameters["creep_stiffness"])
        for i, c in enumerate(creep, start=1):
            if not (c >= 0.0 and math.isfinite(c)):
                raise CobotValueError(f"creep_stiffness[{i}] = {c} N/rad; expected a finite "
                                      f"stiffness >= 0 (0: a rigid CVT)")
        if not any(creep):
            creep = None
    if sideslip is None and noise is None and creep is None:
        return None
    return PlantDisturbance(sideslip, noise, creep)


def plant_start(parameters):
    """The plant's initial configuration R(0) and steering angles phi(0) (rad) from
    its FMU parameters, as float arrays."""
    return (np.array(parameters["R_start"], dtype=float),
            np.array(parameters["phi_start"], dtype=float))


@dataclass(frozen=True)
class DriveSettings:
    """How the operator drives the plant (``docs/force.md``).

    Parameters
    ----------
    drive : {"speed", "force"}
        "speed": the operator sets s_dot (input ``operator_speed``, eq. 2); "force":
        the operator applies the task-space force F (input ``operator_force``) and the
        plant integrates w = sqrt(T.M.T) v from w' = (T.F - b v)/sqrt(T.M.T).
    mass : float
        Payload mass m (kg): M_k for every length coordinate.
    rotational_inertia : float
        J (kg m^2): M_k for every angle coordinate (Scooter's theta).
    damping : float
        b (N s/m) along the motion: force -b v T.
    v_start : float
        Speed v(0) along T(0) (length unit/s).
    """

    drive: str = "speed"
    mass: float = 1.0
    rotational_inertia: float = 1.0
    damping: float = 0.0
    v_start: float = 0.0


def _check_choice(parameters, name, choices):
    value = parameters[name]
    if value not in choices:
        raise CobotValueError(f"{name} = {value!r}; expected one of {list(choices)}")
    return value


def _check_inertia(parameters):
    """(mass, rotational_inertia, damping) from parameters, checked."""
    return (check_positive(parameters["mass"], "mass", "kg"),
            check_positive(parameters["rotational_inertia"], "rotational_inertia", "kg m^2"),
            check_nonnegative(parameters["damping"], "damping", "N s/m"))


def drive_parameters(settings):
    """The Cobot FMU's drive parameters (:data:`DRIVE_PARAMETERS`) for
    :class:`DriveSettings`."""
    return {"drive": str(settings.drive), "mass": float(settings.mass),
            "rotational_inertia": float(settings.rotational_inertia),
            "damping": float(settings.damping), "v_start": float(settings.v_start)}


def drive_settings(parameters):
    """The :class:`DriveSettings` the Cobot FMU's parameters describe (missing ones
    keep the defaults), checked: CobotValueError naming the parameter that is wrong
    (a drive other than "speed"/"force", a non-positive mass or inertia, a negative
    damping, anything not finite)."""
    values = {**drive_parameters(DriveSettings()), **{k: parameters[k] for k in DRIVE_PARAMETERS
                                                      if k in parameters}}
    drive = _check_choice(values, "drive", DRIVES)
    mass, inertia, damping = _check_inertia(values)
    v_start = float(values["v_start"])
    if not math.isfinite(v_start):
        raise CobotValueError(f"v_start must be finite (length unit/s), got {v_start}")
    return DriveSettings(drive, mass, inertia, damping, v_start)


# -- walls: the text form of the Controller FMU's ``walls`` parameter ------------------

#: wall type -> (its fields in text order, the required ones)
WALL_FIELDS = {"line": (("point", "direction", "free"), ("point", "direction", "free")),
               "circle": (("center", "radius", "axis1", "axis2", "free"),
                          ("center", "radius", "free")),
               "spline": (("waypoints", "closed", "free"), ("waypoints", "free"))}
#: text field -> key of the wall specification (the others are the same)
_WALL_KEYS = {"free": "free_side"}
WALLS_GRAMMAR = ("walls separated by '|', each 'line point X Y direction X Y free left|right', "
                 "'circle center X Y radius R [axis1 X Y] [axis2 X Y] free left|right' or "
                 "'spline waypoints X Y; X Y; ... [closed 0|1] free left|right'")


def _format_field(name, value):
    if name == "free":
        return f"free {value}"
    if name == "closed":
        return f"closed {int(bool(value))}"
    if name == "radius":
        return f"radius {float(value)!r}"
    if name == "waypoints":
        return f"waypoints {format_points(value)}"
    return f"{name} {format_numbers(value)}"


def format_walls(walls):
    """The text form of wall specifications read back exactly by :func:`parse_walls`.

    Parameters
    ----------
    walls : sequence of dict
        Wall specifications: a path specification (:func:`~cobotfmi.core.paths.make_path`:
        "line", "circle" or "spline") with ``free_side`` "left" or "right" (the free
        side along the wall's direction of increasing s).

    Returns
    -------
    str
        e.g. ``"line point 1.0 0.0 direction 0.0 1.0 free left | circle center 0.0 0.0
        radius 0.3 free right"``; ``""`` for no walls.
    """
    texts = []
    for i, wall in enumerate(walls, start=1):
        kind = wall.get("type")
        if kind not in WALL_FIELDS:
            raise CobotValueError(f"wall {i}: type {kind!r}; expected one of {list(WALL_FIELDS)}")
        fields, required = WALL_FIELDS[kind]
        allowed = {"type", *(_WALL_KEYS.get(f, f) for f in fields)}
        unknown = sorted(set(wall) - allowed)
        if unknown:
            raise CobotValueError(f"wall {i} ({kind}): unexpected {unknown}; expected some of "
                                  f"{sorted(allowed)}")
        missing = [f for f in required if _WALL_KEYS.get(f, f) not in wall]
        if missing:
            raise CobotValueError(f"wall {i} ({kind}): missing {[_WALL_KEYS.get(f, f) for f in missing]}")
        if wall["free_side"] not in FREE_SIDES:
            raise CobotValueError(f"wall {i} ({kind}): free_side = {wall['free_side']!r}; expected "
                                  f"one of {list(FREE_SIDES)}")
        parts = [kind]
        for field in fields:  # a spline's "closed" always, as parse_walls gives it back
            key = _WALL_KEYS.get(field, field)
            if key in wall or field == "closed":
                parts.append(_format_field(field, wall.get(key, False)))
        texts.append(" ".join(parts))
    return " | ".join(texts)


def _wall_numbers(tokens, where, name, count):
    values = parse_numbers(" ".join(tokens), f"{where}: {name}")
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise CobotValueError(f"{where}: {name} needs {count} finite number(s), got "
                              f"{' '.join(tokens)!r}")
    return values


def _parse_wall(text, index, dimension):
    where = f"walls: wall {index}"
    tokens = text.replace(",", " ").replace(";", " ; ").split()
    if not tokens:
        raise CobotValueError(f"{where} is empty; expected {WALLS_GRAMMAR}")
    kind = tokens[0]
    if kind not in WALL_FIELDS:
        raise CobotValueError(f"{where}: type {kind!r}; expected one of {list(WALL_FIELDS)}")
    where = f"{where} ({kind})"
    fields, required = WALL_FIELDS[kind]
    groups, current = {}, None
    for token in tokens[1:]:
        if token in fields:
            if token in groups:
                raise CobotValueError(f"{where}: field {token!r} given twice")
            current = groups[token] = []
        elif current is None or (token.isalpha() and token not in ("left", "right", "inf",
                                                                   "nan", "true", "false")):
            raise CobotValueError(f"{where}: unexpected {token!r}; expected one of the fields "
                                  f"{list(fields)}")
        else:
            current.append(token)
    missing = [f for f in required if f not in groups]
    if missing:
        raise CobotValueError(f"{where}: missing field(s) {missing}; expected {WALLS_GRAMMAR}")
    wall = {"type": kind}
    for name, values in groups.items():
        if name == "free":
            if len(values) != 1 or values[0] not in FREE_SIDES:
                raise CobotValueError(f"{where}: free {' '.join(values)!r}; expected 'free left' "
                                      f"or 'free right'")
            wall["free_side"] = values[0]
        elif name == "closed":
            flags = {"0": False, "1": True, "false": False, "true": True}
            if len(values) != 1 or values[0] not in flags:
                raise CobotValueError(f"{where}: closed {' '.join(values)!r}; expected 'closed 0' "
                                      f"or 'closed 1'")
            wall["closed"] = flags[values[0]]
        elif name == "radius":
            wall["radius"] = _wall_numbers(values, where, name, 1)[0]
        elif name == "waypoints":
            points = parse_points(" ".join(values), dimension, f"{where}: waypoints")
            if not all(math.isfinite(x) for p in points for x in p):
                raise CobotValueError(f"{where}: waypoints must be finite numbers")
            wall["waypoints"] = points
        else:
            wall[name] = _wall_numbers(values, where, name, dimension)
    if kind == "spline":
        wall.setdefault("closed", False)
    return wall


def parse_walls(text, dimension):
    """The wall specifications a ``walls`` text describes (the inverse of
    :func:`format_walls`; coordinates have ``dimension`` numbers each).

    Raises
    ------
    CobotValueError
        Naming the wall (1-based) and the field that is wrong, and the grammar.
    """
    if not text.strip():
        return []
    return [_parse_wall(part, i, dimension) for i, part in enumerate(text.split("|"), start=1)]


# -- path ------------------------------------------------------------------------------

def path_parameters(spec):
    """The Controller FMU's path parameters for a path specification of
    :func:`cobotfmi.core.paths.make_path`."""
    kind = spec["type"]
    params = {"path_type": kind}
    if kind == "line":
        params["path_point"] = _floats(spec["point"])
        params["path_direction"] = _floats(spec["direction"])
    elif kind in PATH_AXES:
        params["path_center"] = _floats(spec["center"])
        params["path_radius"] = float(spec["radius"])
        if kind == "helix":
            params["path_rise_per_radian"] = float(spec["rise_per_radian"])
        for k in (1, 2, 3):
            if f"axis{k}" in spec:
                params[f"path_axis{k}"] = _floats(spec[f"axis{k}"])
    elif kind == "spline":
        params["path_waypoints"] = format_points(spec["waypoints"])
        params["path_closed"] = bool(spec.get("closed", False))
    else:
        raise CobotValueError(f"path type {kind!r}; expected one of {list(PATH_TYPES)}")
    return params


def path_spec(parameters, dimension):
    """The path specification (for :func:`~cobotfmi.core.paths.make_path`) that the
    Controller FMU's path parameters describe; spline waypoints have ``dimension``
    coordinates each."""
    kind = parameters["path_type"]
    if kind == "line":
        return {"type": "line", "point": parameters["path_point"],
                "direction": parameters["path_direction"]}
    if kind in PATH_AXES:
        spec = {"type": kind, "center": parameters["path_center"],
                "radius": parameters["path_radius"]}
        if kind == "helix":
            spec["rise_per_radian"] = parameters["path_rise_per_radian"]
        for k in PATH_AXES[kind]:
            if f"path_axis{k}" in parameters:
                spec[f"axis{k}"] = parameters[f"path_axis{k}"]
        return spec
    if kind == "spline":
        return {"type": "spline", "closed": bool(parameters.get("path_closed", False)),
                "waypoints": parse_points(parameters["path_waypoints"], dimension,
                                          "path_waypoints")}
    raise CobotValueError(f"path_type = {kind!r}; expected one of {list(PATH_TYPES)}")


# -- controller ------------------------------------------------------------------------

@dataclass(frozen=True)
class ControllerSettings:
    """What a scenario tells its path-following controller.

    Parameters
    ----------
    path : dict
        Path specification for :func:`~cobotfmi.core.paths.make_path`.
    poles : tuple of two (paper) or three (integral) complex or float
        Outer-loop poles per unit path length (paper eq. 40; ``docs/integral.md``).
    outer_loop : {"paper", "integral"}
        The paper's nu = -k_p dR - k_d dR', or the loop with integral action
        nu = -k_i z - k_p dR - k_d dR', z' = dR (mode "path" only).
    s_p0 : float or None
        Initial reference path length s_p(0); None: the path point closest to R(0).
    s_p_prime0 : float or None
        Initial d s_p / d s_T; None: T(0) . T_p(s_p(0)).
    agreement_gain : float
        Low-level CVT agreement gain (1/length unit), redundant cobots only.
    steering_rate_limit : float
        Largest commanded |steering rate| (rad/s); inf for none.
    singularity_threshold : float
        Smallest |T . T_p| used by the linearising controller.
    mode : {"path", "free", "walls"}
        Follow ``path``; move as the free body M R'' = F - b R' (``path`` may be None);
        free with ``walls`` (``docs/force.md``).
    mass, rotational_inertia, damping : float
        The payload's task inertia M (kg; kg m^2 for angle coordinates) and damping b
        (N s/m) the free-body command assumes (mode != "path").
    caster_speed : float
        v0 (length unit/s): below it the free-mode turn rate is regularised.
    walls : tuple of dict
        Wall specifications (see :func:`format_walls`), mode "walls".
    wall_release_force : float
        F_release (N): the push into the free region that leaves a wall.
    """

    path: Mapping | None
    poles: tuple = (-2.0, -2.0)
    outer_loop: str = "paper"
    s_p0: float | None = None
    s_p_prime0: float | None = None
    agreement_gain: float = 10.0
    steering_rate_limit: float = math.inf
    singularity_threshold: float = 0.05
    mode: str = "path"
    mass: float = 1.0
    rotational_inertia: float = 1.0
    damping: float = 0.0
    caster_speed: float = 0.05
    walls: tuple = ()
    wall_release_force: float = 5.0


def controller_parameters(architecture_values, settings, start):
    """The Controller FMU's parameters.

    Parameters
    ----------
    architecture_values : dict
        From :func:`architecture_parameters`.
    settings : ControllerSettings
    start : (float, float)
        The initial controller state (s_p(0), s_p'(0)) the scenario resolves to; written
        to ``s_p_start`` and ``s_p_prime_start`` (the FMU derives them again itself
        where ``settings`` leave them to it). Not used without a path (free mode, walls).
    """
    params = dict(architecture_values)
    if settings.path is not None:
        params.update(path_parameters(settings.path))
    for i, pole in enumerate((complex(p) for p in settings.poles), start=1):
        params[f"pole_{i}_real"] = pole.real
        params[f"pole_{i}_imag"] = pole.imag
    if settings.path is not None:  # the path law's start (free mode and walls have none)
        params["s_p_start_closest"] = settings.s_p0 is None
        params["s_p_start"] = float(start[0])
        params["s_p_prime_start_from_tangent"] = settings.s_p_prime0 is None
        params["s_p_prime_start"] = float(start[1])
    params["agreement_gain"] = float(settings.agreement_gain)
    limit = settings.steering_rate_limit
    params["steering_rate_limit"] = 0.0 if math.isinf(limit) else float(limit)
    params["singularity_threshold"] = float(settings.singularity_threshold)
    if settings.mode != "path":  # a path-following controller gets what it always got
        params.update(mode_parameters(settings))
    if settings.outer_loop != "paper":  # and so does a paper-loop one
        params["outer_loop"] = str(settings.outer_loop)
    return params


def mode_parameters(settings):
    """The Controller FMU's mode parameters (:data:`MODE_PARAMETERS`) of
    :class:`ControllerSettings`."""
    return {"mode": str(settings.mode), "mass": float(settings.mass),
            "rotational_inertia": float(settings.rotational_inertia),
            "damping": float(settings.damping), "caster_speed": float(settings.caster_speed),
            "walls": format_walls(settings.walls),
            "wall_release_force": float(settings.wall_release_force)}


def controller_settings(parameters, dimension):
    """The :class:`ControllerSettings` the Controller FMU's parameters describe
    (``dimension``: the task-space dimension n)."""
    outer_loop = parameters.get("outer_loop", "paper")
    try:
        check_outer_loop(outer_loop)
    except ValueError as error:
        raise CobotValueError(str(error)) from None
    count = 3 if outer_loop == "integral" else 2
    poles = [complex(parameters[f"pole_{i}_real"], parameters[f"pole_{i}_imag"])
             for i in range(1, count + 1)]
    limit = parameters["steering_rate_limit"]
    mode = mode_settings(parameters, dimension)
    if outer_loop != "paper" and mode["mode"] != "path":
        raise CobotValueError(f"outer_loop = {outer_loop!r} is for mode 'path'; mode "
                              f"{mode['mode']!r} needs outer_loop = 'paper'")
    return ControllerSettings(
        path=path_spec(parameters, dimension) if mode["mode"] == "path" else None,
        poles=tuple(z.real if z.imag == 0.0 else z for z in poles),
        outer_loop=outer_loop,
        s_p0=None if parameters.get("s_p_start_closest", True) else parameters["s_p_start"],
        s_p_prime0=(None if parameters.get("s_p_prime_start_from_tangent", True)
                    else parameters["s_p_prime_start"]),
        agreement_gain=parameters["agreement_gain"],
        steering_rate_limit=limit if limit > 0.0 else math.inf,
        singularity_threshold=parameters["singularity_threshold"], **mode)


def mode_settings(parameters, dimension):
    """The mode fields of :class:`ControllerSettings` (keyword -> value) that the
    Controller FMU's mode parameters describe (missing ones keep the defaults),
    checked: CobotValueError naming the parameter that is wrong."""
    default = ControllerSettings(path=None)
    values = {**mode_parameters(default), **{k: parameters[k] for k in MODE_PARAMETERS
                                             if k in parameters}}
    mode = _check_choice(values, "mode", MODES)
    mass, inertia, damping = _check_inertia(values)
    caster_speed = check_positive(values["caster_speed"], "caster_speed", "length unit/s")
    release = check_positive(values["wall_release_force"], "wall_release_force", "N")
    if values["walls"].strip() and dimension != 2:
        raise CobotValueError(f"walls: virtual walls need a two-dimensional task space; this "
                              f"cobot's has dimension {dimension}")
    walls = tuple(parse_walls(values["walls"], dimension))
    if walls and mode != "walls":
        raise CobotValueError(f"walls are given but mode = {mode!r}; walls need mode 'walls'")
    if mode == "walls" and not walls:
        raise CobotValueError(f"walls: mode 'walls' needs at least one wall, got an empty walls "
                              f"text; expected {WALLS_GRAMMAR}")
    return {"mode": mode, "mass": mass, "rotational_inertia": inertia, "damping": damping,
            "caster_speed": caster_speed, "walls": walls, "wall_release_force": release}


def controller_start(parameters):
    """The start values (s_p_start, s_p_prime_start) recorded in the Controller FMU's
    parameters."""
    return parameters["s_p_start"], parameters["s_p_prime_start"]


def steering_controller(kinematics, settings):
    """The steering controller (paper Fig. 7, left) of a cobot for its settings.

    Parameters
    ----------
    kinematics : cobotfmi.core.kinematics.CobotKinematics
    settings : ControllerSettings

    Returns
    -------
    cobotfmi.core.loop.SteeringLaw
        Its ``controller.path`` is the path built from ``settings.path``.
    """
    path = make_path(settings.path, kinematics.task_dimension)
    controller = PathFollowingLaw(path, poles=settings.poles,
                                  singularity_threshold=settings.singularity_threshold,
                                  outer_loop=settings.outer_loop)
    return SteeringLaw(kinematics, controller, settings.agreement_gain,
                              settings.steering_rate_limit)


def free_mode_laws(kinematics, settings):
    """The free-mode law and, in mode "walls", the wall mode machine of a controller
    (the one place both are built from :class:`ControllerSettings`).

    Returns
    -------
    M : ndarray, shape (n,)
        The task inertia diag(M_k) of ``mass`` and ``rotational_inertia``
        (:func:`~cobotfmi.core.force.task_inertia`).
    free_law : cobotfmi.core.force.FreeModeLaw
        With ``damping`` and ``caster_speed``.
    wall_modes : cobotfmi.core.walls.WallModes or None
        The walls' law uses the controller's poles, singularity threshold, agreement
        gain and steering-rate limit; None unless the mode is "walls".
    """
    M = task_inertia(kinematics.maps.TASK_COORDINATES, settings.mass, settings.rotational_inertia)
    free_law = FreeModeLaw(kinematics, M, settings.damping, settings.caster_speed,
                           settings.agreement_gain, settings.steering_rate_limit)
    wall_modes = None
    if settings.mode == "walls":
        walls = make_walls(settings.walls, kinematics.task_dimension)
        wall_modes = WallModes(kinematics, walls, settings.poles, settings.singularity_threshold,
                               settings.agreement_gain, settings.steering_rate_limit,
                               settings.wall_release_force)
    return M, free_law, wall_modes


def mode_steering(kinematics, settings):
    """The mode-aware steering component of a free or walls controller.

    Parameters
    ----------
    kinematics : cobotfmi.core.kinematics.CobotKinematics
    settings : ControllerSettings
        With mode "free" or "walls" (mode "path" is :func:`steering_controller`'s).

    Returns
    -------
    cobotfmi.core.components.ModeSteeringComponent
        With the laws of :func:`free_mode_laws`.
    """
    if settings.mode not in ("free", "walls"):
        raise CobotValueError(f"mode = {settings.mode!r}; the mode-aware steering is for "
                              f"'free' or 'walls'")
    _, free_law, wall_modes = free_mode_laws(kinematics, settings)
    return ModeSteeringComponent(kinematics, settings.mode, free_law, wall_modes)


# -- operator --------------------------------------------------------------------------

def operator_parameters(spec):
    """The Operator FMU's parameters for an operator specification of
    :func:`cobotfmi.core.operator.make_operator`."""
    spec = dict(spec)
    kind = spec.pop("type", None)
    if kind == "constant":
        return {"profile": "constant", "speed": float(spec.get("speed", 1.0))}
    if kind == "ramp":
        unknown = sorted(set(spec) - set(RAMP_PARAMETERS))
        if unknown:
            raise CobotValueError(f"ramp operator: unexpected {unknown}; expected some of "
                                  f"{list(RAMP_PARAMETERS)}")
        return {"profile": "ramp", **{RAMP_PARAMETERS[k]: float(v) for k, v in spec.items()}}
    if kind == "table":
        return {"profile": "table", "table_times": format_numbers(spec["times"]),
                "table_speeds": format_numbers(spec["speeds"])}
    if kind in FORCE_PROFILES:
        return _force_operator_parameters(kind, spec)
    raise CobotValueError(f"unknown operator type {kind!r}; expected one of "
                          f"{list(PROFILES + FORCE_PROFILES)}")


def _operator_dimension(kind, points):
    """n of a force profile: the length of its vectors, the same for all, 1..6."""
    sizes = {len(p) for p in points}
    if len(sizes) != 1 or not 1 <= next(iter(sizes)) <= OPERATOR_FORCE_SIZE:
        raise CobotValueError(f"{kind} operator: every vector must have the same number (1 to "
                              f"{OPERATOR_FORCE_SIZE}) of components, got lengths {sorted(sizes)}")
    return sizes.pop()


def _force_operator_parameters(kind, spec):
    """Operator FMU parameters of the force profiles "force", "force_table", "hand"."""
    expected = {"force": {"force"}, "force_table": {"times", "forces"},
                "hand": {"times", "waypoints", *HAND_PARAMETERS}}[kind]
    unknown = sorted(set(spec) - expected)
    if unknown:
        raise CobotValueError(f"{kind} operator: unexpected {unknown}; expected some of "
                              f"{sorted(expected)}")
    try:
        if kind == "force":
            force = _floats(spec["force"])
            n = _operator_dimension(kind, [force])
            return {"profile": "force", "dimension": n,
                    "force": force + [0.0] * (OPERATOR_FORCE_SIZE - n)}
        if kind == "force_table":
            n = _operator_dimension(kind, spec["forces"])
            return {"profile": "force_table", "dimension": n,
                    "table_times": format_numbers(spec["times"]),
                    "table_forces": format_points(spec["forces"])}
        n = _operator_dimension(kind, spec["waypoints"])
        params = {"profile": "hand", "dimension": n, "hand_times": format_numbers(spec["times"]),
                  "hand_waypoints": format_points(spec["waypoints"])}
    except KeyError as error:
        raise CobotValueError(f"{kind} operator: missing {error.args[0]!r}") from None
    for key, name in HAND_PARAMETERS.items():
        if key in spec:
            value = float(spec[key])
            # the FMU's hand_force_limit 0 stands for no limit (as steering_rate_limit)
            params[name] = 0.0 if key == "force_limit" and math.isinf(value) else value
    return params


def operator_spec(parameters):
    """The operator specification the Operator FMU's parameters describe (parameters
    left out keep the operator model's defaults)."""
    profile = parameters.get("profile")
    if profile == "constant":
        return {"type": "constant", **({"speed": parameters["speed"]}
                                       if "speed" in parameters else {})}
    if profile == "ramp":
        return {"type": "ramp", **{key: parameters[name] for key, name in RAMP_PARAMETERS.items()
                                   if name in parameters}}
    if profile == "table":
        return {"type": "table",
                "times": parse_numbers(parameters["table_times"], "table_times"),
                "speeds": parse_numbers(parameters["table_speeds"], "table_speeds")}
    if profile in FORCE_PROFILES:
        return _force_operator_spec(profile, parameters)
    raise CobotValueError(f"profile = {profile!r}; expected one of "
                          f"{list(PROFILES + FORCE_PROFILES)}")


def _force_operator_spec(profile, parameters):
    dimension = parameters.get("dimension", 2)
    if dimension != int(dimension) or not 1 <= dimension <= OPERATOR_FORCE_SIZE:
        raise CobotValueError(f"dimension = {dimension!r}; expected an integer from 1 to "
                              f"{OPERATOR_FORCE_SIZE} (the task-space dimension n)")
    n = int(dimension)
    if profile == "force":
        force = _floats(parameters["force"])
        if any(x != 0.0 for x in force[n:]):
            raise CobotValueError(f"force: entries beyond dimension = {n} must be 0, got "
                                  f"{force[n:]}")
        return {"type": "force", "force": force[:n]}
    if profile == "force_table":
        return {"type": "force_table",
                "times": parse_numbers(parameters["table_times"], "table_times"),
                "forces": parse_points(parameters["table_forces"], n, "table_forces")}
    spec = {"type": "hand", "times": parse_numbers(parameters["hand_times"], "hand_times"),
            "waypoints": parse_points(parameters["hand_waypoints"], n, "hand_waypoints")}
    for key, name in HAND_PARAMETERS.items():
        if name in parameters:
            value = float(parameters[name])
            spec[key] = math.inf if key == "force_limit" and value == 0.0 else value
    return spec


def operator_model(spec, dimension=None):
    """The operator model of an operator specification: s_dot(t) for a speed profile,
    the force profile F(t, R, R_dot) (:func:`~cobotfmi.core.operator.make_force_profile`,
    ``dimension`` force components if given) for a force profile."""
    if spec.get("type") in FORCE_PROFILES:
        return make_force_profile(spec, dimension)
    return make_operator(spec)
