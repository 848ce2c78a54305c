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

Numpy only, relative imports only: it travels into every FMU with the rest of core.
"""

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from .controller import PathFollowingLaw
from .errors import CobotValueError
from .loop import SteeringLaw
from .operator import make_operator
from .paths import make_path
from .perturbation import PlantDisturbance, PlantPerturbation, SensorNoise

PATH_TYPES = ("line", "circle", "helix", "spline")
PROFILES = ("constant", "ramp", "table")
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
#: names of the Controller FMU's path parameters
PATH_PARAMETERS = ("path_type", "path_point", "path_direction", "path_center", "path_radius",
                   "path_rise_per_radian", "path_axis1", "path_axis2", "path_axis3",
                   "path_waypoints", "path_closed")
#: names of the Operator FMU's parameters
OPERATOR_PARAMETERS = ("profile", "speed", *RAMP_PARAMETERS.values(), "table_times",
                       "table_speeds")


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


def plant_parameters(architecture_values, R0, phi0, perturbation=None):
    """The Cobot (plant) FMU's parameters: architecture values, R(0) and phi(0), and the
    plant perturbation's.

    Parameters
    ----------
    architecture_values : dict
        From :func:`architecture_parameters` (the nominal, controller's, values).
    R0 : array_like, shape (n,)
        Initial configuration (task units).
    phi0 : array_like, shape (p,)
        Initial steering angles (rad).
    perturbation : PlantPerturbation, optional
        Its ``parameters`` replace the nominal architecture values (geometry error);
        its sideslip and sensor noise add :func:`perturbation_parameters`. None or a
        zero perturbation: exactly the nominal plant's parameters.
    """
    values = dict(architecture_values)
    if perturbation is not None:
        values.update(perturbation.parameters)
    params = {**values, "R_start": _floats(R0), "phi_start": _floats(phi0)}
    if perturbation is not None:
        params.update(perturbation_parameters(perturbation))
    return params


#: the Cobot FMU's perturbation parameters (issue 12), besides the architecture's
PERTURBATION_PARAMETERS = ("sideslip", "noise_R", "noise_phi", "noise_seed")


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
    return PlantPerturbation(geometry, sideslip, disturbance.sensor_noise)


def plant_disturbance(parameters):
    """The run-time :class:`~cobotfmi.core.perturbation.PlantDisturbance` of the Cobot
    FMU's perturbation parameters (sideslip, noise_R, noise_phi, noise_seed), or None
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
    if sideslip is None and noise is None:
        return None
    return PlantDisturbance(sideslip, noise)


def plant_start(parameters):
    """The plant's initial configuration R(0) and steering angles phi(0) (rad) from
    its FMU parameters, as float arrays."""
    return (np.array(parameters["R_start"], dtype=float),
            np.array(parameters["phi_start"], dtype=float))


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
    poles : tuple of two complex or float
        Outer-loop poles per unit path length (paper eq. 40).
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
    """

    path: Mapping
    poles: tuple = (-2.0, -2.0)
    s_p0: float | None = None
    s_p_prime0: float | None = None
    agreement_gain: float = 10.0
    steering_rate_limit: float = math.inf
    singularity_threshold: float = 0.05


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
        where ``settings`` leave them to it).
    """
    params = dict(architecture_values)
    params.update(path_parameters(settings.path))
    for i, pole in enumerate((complex(p) for p in settings.poles), start=1):
        params[f"pole_{i}_real"] = pole.real
        params[f"pole_{i}_imag"] = pole.imag
    params["s_p_start_closest"] = settings.s_p0 is None
    params["s_p_start"] = float(start[0])
    params["s_p_prime_start_from_tangent"] = settings.s_p_prime0 is None
    params["s_p_prime_start"] = float(start[1])
    params["agreement_gain"] = float(settings.agreement_gain)
    limit = settings.steering_rate_limit
    params["steering_rate_limit"] = 0.0 if math.isinf(limit) else float(limit)
    params["singularity_threshold"] = float(settings.singularity_threshold)
    return params


def controller_settings(parameters, dimension):
    """The :class:`ControllerSettings` the Controller FMU's parameters describe
    (``dimension``: the task-space dimension n)."""
    poles = [complex(parameters["pole_1_real"], parameters["pole_1_imag"]),
             complex(parameters["pole_2_real"], parameters["pole_2_imag"])]
    limit = parameters["steering_rate_limit"]
    return ControllerSettings(
        path=path_spec(parameters, dimension),
        poles=tuple(z.real if z.imag == 0.0 else z for z in poles),
        s_p0=None if parameters["s_p_start_closest"] else parameters["s_p_start"],
        s_p_prime0=(None if parameters["s_p_prime_start_from_tangent"]
                    else parameters["s_p_prime_start"]),
        agreement_gain=parameters["agreement_gain"],
        steering_rate_limit=limit if limit > 0.0 else math.inf,
        singularity_threshold=parameters["singularity_threshold"])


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
                                         singularity_threshold=settings.singularity_threshold)
    return SteeringLaw(kinematics, controller, settings.agreement_gain,
                              settings.steering_rate_limit)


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
    raise CobotValueError(f"unknown operator type {kind!r}; expected one of {list(PROFILES)}")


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
    raise CobotValueError(f"profile = {profile!r}; expected one of {list(PROFILES)}")


def operator_model(spec):
    """The operator model s_dot(t) of an operator specification."""
    return make_operator(spec)
