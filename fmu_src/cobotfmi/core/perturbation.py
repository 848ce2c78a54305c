"""Plant-side perturbations the controller does not know about.

The paper leaves robustness open ("model error, sideslip of the wheels"). Three kinds
of perturbation act on the *plant* only; the controller keeps its nominal model:

Geometry error
    The plant's architecture parameters (the jib's rho, Scooter's wheel positions
    l_i1, l_i2) differ from the controller's. Nothing in this module: the plant is
    simply built with other parameter values (:class:`PlantPerturbation.parameters`).
Sideslip delta_i (rad) per CVT
    The allowed direction the plant realises is the one of CVT i steered by
    phi_i + delta_i: the plant moves along T(R, phi + delta) while it reports (and
    the controller measures) phi. For a steered wheel (t(phi) = (cos phi, sin phi)
    in the fixed frame, eqs. 19-21) this is exactly a wheel that slips sideways at
    the constant slip angle delta_i: its contact point moves at the heading
    phi_i + delta_i. For a generic CVT with tangent map t(phi) the coupling-space
    direction turns from beta(phi_i) to beta(phi_i + delta_i), to first order by
    (d beta / d phi) delta_i (for the tetrahedral CVT of eq. 25,
    d beta / d phi = -sqrt2 / (1 + cos^2 phi)). See ``docs/perturbations.md``.
Kinematic creep C_i (N/rad) per CVT, force-driven plant only
    CVT i slips sideways by delta_i = F_lat,i / C_i under the lateral force it carries
    (:func:`~cobotfmi.core.force.creep_angles`): a sideslip whose angle follows the load,
    0 or absent for a rigid CVT. See ``docs/force.md``.
Sensor noise
    The measured outputs R_measured = R + sigma_R n_R and phi_measured =
    phi + sigma_phi n_phi, with standard normal n drawn once per communication step
    from a counter-based generator (:func:`standard_normal`): splitmix64 of
    (seed, step index, channel) and the Box-Muller transform. The same integer and
    libm operations in the native plant give the same noise bit for bit; an FMU state
    carries the step index, so restoring a state reproduces the noise.

:func:`plant_perturbation` checks a perturbation given as data (a dict, as a scenario
or a sweep declares it) and returns a :class:`PlantPerturbation`; its
:meth:`~PlantPerturbation.disturbance` is the run-time object the plant component
uses (None when nothing disturbs the plant's motion or sensors).

Numpy and the standard library only: it travels into the pythonfmu FMUs.
"""

import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from .errors import CobotValueError

#: keys of a perturbation specification
PERTURBATION_KEYS = ("parameters", "sideslip", "sensor_noise", "creep_stiffness")
#: keys of its sensor-noise specification
NOISE_KEYS = ("R", "phi", "seed")
#: largest |sideslip| (rad): beyond it the CVT would roll against its steering
SIDESLIP_LIMIT = 0.5 * math.pi
#: largest seed (the FMU parameter noise_seed is a 32-bit FMI Integer)
SEED_LIMIT = 2**31 - 1

_MASK64 = (1 << 64) - 1
_TWO_PI = 6.283185307179586  # 2 pi as the double nearest to it, the same literal in C


# -- the counter-based generator ---------------------------------------------------------

def splitmix64(x):
    """The splitmix64 finaliser of a 64-bit unsigned integer (Steele, Lea and Flood,
    "Fast splittable pseudorandom number generators", OOPSLA 2014), as a Python int.

    Identical to cobot_splitmix64 in native/runtime/cobot_perturbation.c (uint64_t
    arithmetic wraps modulo 2^64; here every product is masked to 64 bits).
    """
    z = (x + 0x9E3779B97F4A7C15) & _MASK64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK64
    return z ^ (z >> 31)


def counter_bits(seed, step, channel, draw):
    """64 random bits for (seed, step index, channel, draw 0 or 1):
    splitmix64(splitmix64(splitmix64(seed) ^ step) ^ (2 channel + draw))."""
    h = splitmix64(seed & _MASK64)
    h = splitmix64(h ^ (step & _MASK64))
    return splitmix64(h ^ ((2 * channel + draw) & _MASK64))


def open_uniform(bits):
    """A uniform number in (0, 1) from 64 bits: ((bits >> 12) + 1/2) 2^-52, exact in
    double precision, never 0 or 1."""
    return ((bits >> 12) + 0.5) * 2.220446049250313e-16


def standard_normal(seed, step, channel):
    """A standard normal sample n(seed, step, channel) by the Box-Muller transform:
    sqrt(-2 ln u_1) cos(2 pi u_2) with u_1, u_2 from draws 0 and 1 of
    :func:`counter_bits`. math.log/sqrt/cos are the C library's, as in the native plant.
    """
    u1 = open_uniform(counter_bits(seed, step, channel, 0))
    u2 = open_uniform(counter_bits(seed, step, channel, 1))
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(_TWO_PI * u2)


# -- specification -----------------------------------------------------------------------

@dataclass(frozen=True)
class SensorNoise:
    """Gaussian noise on the measured R and phi.

    Parameters
    ----------
    R : tuple of float, shape (n,)
        Standard deviation per task coordinate (its unit: m, or rad for an angle).
    phi : tuple of float, shape (p,)
        Standard deviation per steering angle (rad).
    seed : int
        Seed of the counter-based generator, 0 <= seed <= 2^31 - 1.

    Channel k < n is R[k+1], channel n + i is phi[i+1]; one sample per channel and
    communication step (step index 0 at the start, k after k steps).
    """

    R: tuple
    phi: tuple
    seed: int = 0

    def measure(self, R, phi, step):
        """(R_measured, phi_measured) at communication step ``step``: R + sigma_R n and
        phi + sigma_phi n; channels with sigma = 0 are passed through unchanged."""
        n = len(self.R)
        R_measured = np.array(R, dtype=float)
        phi_measured = np.array(phi, dtype=float)
        for k, sigma in enumerate(self.R):
            if sigma != 0.0:
                R_measured[k] += sigma * standard_normal(self.seed, step, k)
        for i, sigma in enumerate(self.phi):
            if sigma != 0.0:
                phi_measured[i] += sigma * standard_normal(self.seed, step, n + i)
        return R_measured, phi_measured


@dataclass(frozen=True)
class PlantPerturbation:
    """A checked plant perturbation (see the module docstring).

    Parameters
    ----------
    parameters : dict
        Architecture parameter values of the plant that differ from the controller's
        (name -> value in the parameter's unit); empty for none.
    sideslip : tuple of float or None
        delta_i (rad), one per CVT; None for none.
    sensor_noise : SensorNoise or None
    creep_stiffness : tuple of float or None
        C_i (N/rad), one per CVT, 0 for a rigid one; None when all are rigid.
    """

    parameters: Mapping = field(default_factory=dict)
    sideslip: tuple | None = None
    sensor_noise: SensorNoise | None = None
    creep_stiffness: tuple | None = None

    @property
    def is_zero(self):
        """True when the plant is the nominal one."""
        return (not self.parameters and self.sideslip is None and self.sensor_noise is None
                and self.creep_stiffness is None)

    def disturbance(self):
        """The :class:`PlantDisturbance` of the plant's motion and sensors, or None."""
        if self.sideslip is None and self.sensor_noise is None and self.creep_stiffness is None:
            return None
        return PlantDisturbance(self.sideslip, self.sensor_noise, self.creep_stiffness)

    def as_dict(self):
        """The specification form, read back by :func:`plant_perturbation`."""
        spec = {}
        if self.parameters:
            spec["parameters"] = dict(self.parameters)
        if self.sideslip is not None:
            spec["sideslip"] = list(self.sideslip)
        if self.sensor_noise is not None:
            noise = self.sensor_noise
            spec["sensor_noise"] = {"R": list(noise.R), "phi": list(noise.phi), "seed": noise.seed}
        if self.creep_stiffness is not None:
            spec["creep_stiffness"] = list(self.creep_stiffness)
        return spec


def _vector(value, count, what, unit, nonnegative=False, limit=None):
    """A number (the same for every entry) or ``count`` numbers as a float tuple."""
    if isinstance(value, (bool, str)) or value is None:
        raise CobotValueError(f"{what} must be a number or a list of {count} numbers ({unit}), "
                              f"got {value!r}")
    if isinstance(value, (int, float, np.integer, np.floating)):
        values = [float(value)] * count
    else:
        try:
            values = [float(v) for v in value]
        except (TypeError, ValueError):
            raise CobotValueError(f"{what} must be a number or a list of {count} numbers "
                                  f"({unit}), got {value!r}") from None
        if len(values) != count:
            raise CobotValueError(f"{what} has {len(values)} entries; expected {count} (one per "
                                  f"{'CVT' if 'phi' in what or 'sideslip' in what or 'creep' in what else 'coordinate'})"
                                  f" or a single number")
    for k, v in enumerate(values):
        if not math.isfinite(v):
            raise CobotValueError(f"{what}[{k + 1}] must be finite, got {v}")
        if nonnegative and v < 0.0:
            raise CobotValueError(f"{what}[{k + 1}] is a standard deviation and must be >= 0 "
                                  f"{unit}, got {v}")
        if limit is not None and not abs(v) < limit:
            raise CobotValueError(f"{what}[{k + 1}] = {v} {unit}; expected |{what}| < {limit:.6g} "
                                  f"{unit}")
    return tuple(values)


def _seed(value):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
            or not 0 <= int(value) <= SEED_LIMIT:
        raise CobotValueError(f"sensor_noise seed must be an integer in [0, {SEED_LIMIT}], "
                              f"got {value!r}")
    return int(value)


def plant_perturbation(spec, kinematics):
    """Check a perturbation specification against the plant's kinematics.

    Parameters
    ----------
    spec : dict, PlantPerturbation or None
        ``{"parameters": {name: value}, "sideslip": delta or [delta_1 ... delta_p] (rad),
        "sensor_noise": {"R": sigma or [sigma_1 ... sigma_n], "phi": sigma or
        [sigma_1 ... sigma_p] (rad), "seed": int}}``, every key optional.
    kinematics : CobotKinematics
        The nominal (controller's) kinematics: the dimensions and parameter names.

    Returns
    -------
    PlantPerturbation
        Zero entries dropped: a sideslip of zeros is None, noise with all sigma = 0 is
        None, parameters equal to the nominal ones are left out, so that a zero
        perturbation is the nominal plant exactly.

    Raises
    ------
    CobotValueError
        On an unknown key or parameter name, a list of the wrong length, a value that
        is not finite, a negative standard deviation, |sideslip| >= pi/2, a bad seed.
    """
    if spec is None:
        return PlantPerturbation()
    if isinstance(spec, PlantPerturbation):
        spec = spec.as_dict()
    if not isinstance(spec, Mapping):
        raise CobotValueError(f"plant_perturbation must be a table with keys "
                              f"{list(PERTURBATION_KEYS)}, got {spec!r}")
    unknown = sorted(set(spec) - set(PERTURBATION_KEYS))
    if unknown:
        raise CobotValueError(f"plant_perturbation: unknown key(s) {unknown}; expected some of "
                              f"{list(PERTURBATION_KEYS)}")
    n, p = kinematics.task_dimension, kinematics.cvt_count
    nominal = dict(zip(kinematics.parameter_names, kinematics.parameters))
    given = spec.get("parameters") or {}
    if not isinstance(given, Mapping):
        raise CobotValueError(f"plant_perturbation parameters must be a table name -> value, "
                              f"got {given!r}")
    unknown = sorted(set(given) - set(nominal))
    if unknown:
        raise CobotValueError(
            f"plant_perturbation parameters: {kinematics.name} has no parameter(s) {unknown}; "
            f"expected some of {list(nominal)}")
    parameters = {}
    for name, value in given.items():
        (v,) = _vector(value, 1, f"plant_perturbation parameter {name}", "its unit")
        if v != nominal[name]:
            parameters[name] = v
    if parameters:  # the architecture's own checks (ranges, coincident wheels)
        try:
            kinematics.__class__(kinematics.maps, {**nominal, **parameters})
        except CobotValueError as error:
            raise CobotValueError(f"plant_perturbation parameters: {error}") from None
    sideslip = None
    if spec.get("sideslip") is not None:
        sideslip = _vector(spec["sideslip"], p, "sideslip", "rad", limit=SIDESLIP_LIMIT)
        if not any(sideslip):
            sideslip = None
    noise = None
    if spec.get("sensor_noise") is not None:
        raw = spec["sensor_noise"]
        if not isinstance(raw, Mapping):
            raise CobotValueError(f"plant_perturbation sensor_noise must be a table with keys "
                                  f"{list(NOISE_KEYS)}, got {raw!r}")
        unknown = sorted(set(raw) - set(NOISE_KEYS))
        if unknown:
            raise CobotValueError(f"plant_perturbation sensor_noise: unknown key(s) {unknown}; "
                                  f"expected some of {list(NOISE_KEYS)}")
        units = "/".join(dict.fromkeys(u for _, u, _ in kinematics.maps.TASK_COORDINATES))
        sigma_R = _vector(raw.get("R", 0.0), n, "sensor_noise R", units, nonnegative=True)
        sigma_phi = _vector(raw.get("phi", 0.0), p, "sensor_noise phi", "rad", nonnegative=True)
        seed = _seed(raw.get("seed", 0))
        if any(sigma_R) or any(sigma_phi):
            noise = SensorNoise(sigma_R, sigma_phi, seed)
    creep = None
    if spec.get("creep_stiffness") is not None:
        creep = _vector(spec["creep_stiffness"], p, "creep_stiffness", "N/rad", nonnegative=True)
        if not any(creep):
            creep = None
    return PlantPerturbation(parameters, sideslip, noise, creep)


# -- run time ----------------------------------------------------------------------------

class PlantDisturbance:
    """What the plant component does with a perturbation at run time.

    The component integrates its motion on the *realised* steering angles
    phi + delta (so T, the coupling speeds u and the chord checks are the realised
    ones) and reports phi = realised - delta; the measured outputs add the sensor
    noise of the current communication step.

    Parameters
    ----------
    sideslip : sequence of float or None
        delta_i (rad).
    sensor_noise : SensorNoise or None
    creep_stiffness : sequence of float or None
        C_i (N/rad), force-driven plant only (:class:`~cobotfmi.core.components.ForceCobotComponent`).
    """

    def __init__(self, sideslip=None, sensor_noise=None, creep_stiffness=None):
        self.sideslip = None if sideslip is None else np.array(sideslip, dtype=float)
        self.sensor_noise = sensor_noise
        self.creep_stiffness = (None if creep_stiffness is None
                                else np.array(creep_stiffness, dtype=float))

    def realised(self, phi):
        """The steering angles whose allowed direction the plant realises, phi + delta."""
        return phi if self.sideslip is None else phi + self.sideslip

    def reported(self, realised):
        """The steering angles the plant reports, realised - delta."""
        return realised if self.sideslip is None else realised - self.sideslip

    def measure(self, R, phi, step):
        """(R_measured, phi_measured) at communication step ``step`` (copies)."""
        if self.sensor_noise is None:
            return np.array(R, dtype=float), np.array(phi, dtype=float)
        return self.sensor_noise.measure(R, phi, step)
