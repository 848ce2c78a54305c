"""The generated C maps and the C kinematics (cobot_kinematics.c) against the Python core.

For jib, Scooter, unicycle, the two-wheel cart and two test architectures with symbolic
CVTs (one non-redundant, one redundant, which takes the SVD route): every generated map
at random configurations, the CVT tangent maps, the allowed direction T (with and
without a reference; Scooter's power iteration and its SVD fallback), the steering
angles, coupling speeds and steering rates, all to 1e-12 relative; and the errors
(parameters out of range, singular configurations) with messages naming what is wrong.
"""

import math

import numpy as np
import pytest
import sympy as sp

from cobotfmi.architecture import Architecture, Coordinate, Coupling, Parameter, SymbolicCVT
from cobotfmi.core.cvt import Wheel
from cobotfmi.core.errors import ArchitectureError
from native_core_build import NativeError, compiler, library, project_conftest
from parity import RELATIVE
from shared_builds import run_directory

_shared = project_conftest()
ARCHITECTURES, random_motion, random_unit = _shared.ARCHITECTURES, _shared.random_motion, _shared.random_unit

pytestmark = pytest.mark.skipif(compiler() is None,
                                reason="no C compiler (gcc or cc) on PATH: the native runtime "
                                       "cannot be compiled")

#: per-call agreement with the numpy maps, relative to max(1, |value|) (tests/parity.py)
TOLERANCE = RELATIVE


def _symbolic_architectures():
    x, y, phi = sp.symbols("x y phi", real=True)
    k, b = sp.Symbol("k", positive=True), sp.Symbol("b", positive=True)
    elliptic = SymbolicCVT(phi, (sp.cos(phi), k * sp.sin(phi)), name="elliptic CVT", coupling_unit="m")
    ellipse = Architecture(
        name="Ellipse", task=[Coordinate(x, "m"), Coordinate(y, "m")],
        couplings=[Coupling(elliptic, (x + sp.Rational(1, 5) * y**2, y))],
        parameters=[Parameter(k, 0.5, "1", "axis ratio", minimum=1e-3)])
    skid = Architecture(
        name="Skid", task=[Coordinate(x, "m"), Coordinate(y, "m")],
        couplings=[Coupling(Wheel("wheel"), (x, y)),
                   Coupling(elliptic, (b * x, y + sp.Rational(1, 5) * x**2))],
        parameters=[Parameter(k, 0.5, "1", "axis ratio", minimum=1e-3),
                    Parameter(b, 1.5, "1", "scale", minimum=1e-3)],
        parameter_conditions=[(b - sp.Rational(1, 100), "b must exceed 0.01")])
    return {"ellipse": (ellipse, lambda rng: rng.uniform(-2, 2, 2)),
            "skid": (skid, lambda rng: rng.uniform(-2, 2, 2))}


ALL = {**ARCHITECTURES, **_symbolic_architectures()}


@pytest.fixture(params=sorted(ALL), ids=sorted(ALL))
def native_cobot(request, tmp_path_factory):
    """(architecture, Python kinematics, native wrapper, C kinematics, sampler)."""
    architecture, sampler = ALL[request.param]
    native = library(architecture, run_directory(tmp_path_factory) / "native-core")
    return architecture, architecture.kinematics(), native, native.kinematics(), sampler


def close(actual, expected, what):
    actual, expected = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    assert actual.shape == expected.shape, what
    scale = np.maximum(1.0, np.abs(expected))
    error = np.max(np.abs(actual - expected) / scale) if actual.size else 0.0
    assert error <= TOLERANCE, f"{what}: relative difference {error:.3g}\nC  {actual}\nPy {expected}"


def test_every_map_agrees_at_random_configurations(native_cobot):
    architecture, kin, native, _, sampler = native_cobot
    rng = np.random.default_rng(7)
    maps, P = kin.maps, kin.parameters
    n, N, p = kin.task_dimension, kin.joint_dimension, kin.cvt_count
    for _ in range(40):
        R = sampler(rng)
        T, _ = random_motion(rng, n)
        q = kin.joint_coordinates(R) + rng.normal(scale=0.1, size=N)
        close(native.map("joint_map", (N,), R, P), maps.joint_map(R, P), "L")
        close(native.map("joint_jacobian", (N, n), R, P), maps.joint_jacobian(R, P), "J")
        close(native.map("joint_jacobian_derivative", (N, n, n), R, P),
              maps.joint_jacobian_derivative(R, P), "dJ/dR")
        close(native.map("transmission", (p, 2, N), q, P), maps.transmission(q, P), "D_i")
        close(native.map("transmission_derivative", (p, 2, N, N), q, P),
              maps.transmission_derivative(q, P), "dD_i/dq")
        close(native.map("coupling_map", (p, 2), R, P), maps.coupling_map(R, P), "r_i")
        close(native.map("coupling_jacobians", (p, 2, n), R, P), maps.coupling_jacobians(R, P), "J_i")
        close(native.map("coupling_hessians", (p, 2, n, n), R, P), maps.coupling_hessians(R, P), "dJ_i/dR")
        close(native.map("coupling_second_terms", (p, 2), R, T, P), maps.coupling_second_terms(R, T, P),
              "h_i")
        domain = maps.domain_margins(R, P)
        close(native.map("domain_margins", (len(domain),), R, P), domain, "domain margins")
    conditions = maps.parameter_margins(P)
    close(native.map("parameter_margins", (len(conditions),), P), conditions, "parameter margins")


def test_cvt_tangent_maps_and_beta_rates_agree(native_cobot):
    architecture, kin, native, ckin, _ = native_cobot
    for i, (spec, cvt) in enumerate(zip(kin.maps.CVTS, kin.cvts)):
        for phi in np.linspace(-7.0, 7.0, 57):
            assert native.beta_rate(ckin, i, phi) == pytest.approx(cvt.beta_rate(phi), rel=TOLERANCE, abs=0)
            if spec[0] == "tangent_map":
                close(native.cvt_tangent(i, phi, list(kin.parameters)), spec[3](phi, kin.parameters), "t")
                close(native.cvt_tangent(i, phi, list(kin.parameters), derivative=True),
                      spec[4](phi, kin.parameters), "dt/dphi")


def test_allowed_direction_agrees(native_cobot):
    """Random steering angles (CVTs that disagree, for redundant cobots) and angles near
    agreement, with and without a reference direction."""
    _, kin, native, ckin, sampler = native_cobot
    rng = np.random.default_rng(11)
    for trial in range(60):
        R = sampler(rng)
        if trial % 2:
            phi = rng.uniform(-math.pi, math.pi, kin.cvt_count)
        else:
            phi = kin.steering_angles(R, random_unit(rng, kin.task_dimension)) + rng.normal(scale=1e-3, size=kin.cvt_count)
        reference = random_unit(rng, kin.task_dimension) if trial % 3 == 0 else None
        expected = kin.task_tangent(R, phi, reference)
        T, disagreement, margin = native.task_tangent(ckin, R, phi, reference)
        close(T, expected.T, "T")
        close(disagreement, expected.disagreement, "disagreement")
        close(margin, expected.rank_margin, "margin")


def test_scooter_takes_both_routes_and_agrees(tmp_path_factory):
    """Scooter's power iteration (wheels nearly agreeing) and its SVD fallback (wheels far
    from agreeing) both give Python's T, disagreement and margin."""
    architecture, sampler = ARCHITECTURES["scooter"]
    kin = architecture.kinematics()
    native = library(architecture, run_directory(tmp_path_factory) / "native-core")
    ckin = native.kinematics()
    rng = np.random.default_rng(3)
    R = sampler(rng)
    agreeing = kin.steering_angles(R, random_unit(rng, 3))
    for phi in (agreeing, agreeing + [0.0, 1e-6, -2e-6], agreeing + [0.0, 1.5, -2.0]):
        expected = kin.task_tangent(R, phi)
        T, disagreement, margin = native.task_tangent(ckin, R, phi)
        close(T, expected.T, "T")
        close([disagreement, margin], [expected.disagreement, expected.rank_margin], "singular values")


def test_steering_angles_speeds_and_rates_agree(native_cobot):
    _, kin, native, ckin, sampler = native_cobot
    rng = np.random.default_rng(5)
    for _ in range(40):
        R = sampler(rng)
        T, kN = random_motion(rng, kin.task_dimension)
        near = rng.uniform(-4, 4, kin.cvt_count)
        close(native.steering_angles(ckin, R, T), kin.steering_angles(R, T), "phi")
        close(native.steering_angles(ckin, R, T, near), kin.steering_angles(R, T, near), "phi near")
        phi = rng.uniform(-math.pi, math.pi, kin.cvt_count)
        s_dot = rng.uniform(-2, 2)
        close(native.coupling_speeds(ckin, R, T, s_dot, phi), kin.coupling_speeds(R, T, s_dot, phi), "u")
        close(native.steering_rates(ckin, R, T, kN, s_dot, phi),
              kin.steering_rates(R, T, kN, s_dot, phi), "phi_dot")


def test_bad_parameters_are_reported_by_name(tmp_path_factory):
    jib, _ = ARCHITECTURES["jib"]
    native = library(jib, run_directory(tmp_path_factory) / "native-core")
    with pytest.raises(ArchitectureError, match="rho"):
        jib.kinematics({"rho": 0.0})
    with pytest.raises(NativeError, match=r"parameter rho = 0 m/rad is outside its range"):
        native.kinematics([0.0])
    with pytest.raises(NativeError, match="parameter rho must be finite"):
        native.kinematics([math.nan])
    skid, _ = _symbolic_architectures()["skid"]
    native_skid = library(skid, run_directory(tmp_path_factory) / "native-core")
    with pytest.raises(ArchitectureError, match="b must exceed 0.01"):
        skid.kinematics({"b": 0.005})
    with pytest.raises(NativeError, match="invalid parameters: b must exceed 0.01"):
        native_skid.kinematics([0.5, 0.005])


def test_singular_and_non_finite_configurations_are_reported(tmp_path_factory):
    jib, _ = ARCHITECTURES["jib"]
    native = library(jib, run_directory(tmp_path_factory) / "native-core")
    ckin = native.kinematics()
    native.check_configuration(ckin, [0.5, 0.0])
    with pytest.raises(NativeError, match=r"configuration R = \[0, 0\] is singular: the cart is on the boom"):
        native.check_configuration(ckin, [0.0, 0.0])
    with pytest.raises(NativeError, match="configuration R must be finite"):
        native.check_configuration(ckin, [math.inf, 0.0])
    with pytest.raises(NativeError, match="T must be a unit vector"):
        native.steering_angles(ckin, [1.0, 0.0], [2.0, 0.0])


@pytest.mark.parametrize("rows, cols", [(3, 3), (2, 3), (4, 3), (1, 2), (5, 4), (6, 6)])
def test_jacobi_svd_matches_numpy(rows, cols, tmp_path_factory):
    """cobot_svd (one-sided Jacobi, cobot_linalg.c) against numpy.linalg.svd: singular
    values to 1e-14 of the largest, and the right singular vectors up to sign, also for
    nearly rank-deficient matrices (a row that is almost a combination of two others)."""
    import ctypes
    native = library(ARCHITECTURES["unicycle"][0], run_directory(tmp_path_factory) / "native-core")
    rng = np.random.default_rng(rows * 10 + cols)
    for trial in range(30):
        A = rng.normal(size=(rows, cols))
        if trial % 2 and rows >= 3:
            A[2] = 0.3 * A[0] - 1.7 * A[1] + 1e-9 * rng.normal(size=cols)
        A = np.ascontiguousarray(A)
        sv, Vt = np.zeros(cols), np.zeros((cols, cols))
        status = native.lib.cobot_svd(A.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), rows, cols,
                                      sv.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                                      Vt.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
        assert status == 0
        _, expected, expected_Vt = np.linalg.svd(A)
        expected = np.concatenate([expected, np.zeros(cols - len(expected))])
        np.testing.assert_allclose(sv, expected, rtol=0, atol=1e-14 * expected[0])
        np.testing.assert_allclose(Vt @ Vt.T, np.eye(cols), atol=1e-14)
        gaps = np.abs(np.diff(expected))
        for k in range(cols):
            separated = (k == 0 or gaps[k - 1] > 1e-6) and (k == cols - 1 or gaps[k] > 1e-6)
            if separated:
                assert abs(abs(Vt[k] @ expected_Vt[k]) - 1.0) < 1e-12, (k, Vt[k], expected_Vt[k])


def test_code_generation_rejects_what_the_python_generator_rejects():
    from cobotfmi.native.codegen import architecture_c_source
    phi, q = sp.Symbol("phi"), sp.Symbol("q")
    x, y = sp.symbols("x y")
    broken = Architecture(name="Broken", task=[Coordinate(x, "m"), Coordinate(y, "m")],
                          couplings=[Coupling(SymbolicCVT(phi, (sp.cos(phi), q * sp.sin(phi))), (x, y))])
    with pytest.raises(ArchitectureError, match=r"tangent map of CVT 1 uses \['q'\]"):
        architecture_c_source(broken)
    source = architecture_c_source(ARCHITECTURES["jib"][0])
    assert '#include "cobot_arch.h"' in source and "void cobot_arch_coupling_jacobians(" in source
