"""CVT models in steering space: tangent maps, d beta/d phi, inverse maps (eqs. 19-26)."""

import math

import numpy as np
import pytest
import sympy as sp

from cobotfmi.architecture import Architecture, Coordinate, Coupling, SymbolicCVT
from cobotfmi.core.cvt import TetrahedralCVT, Wheel, wrap_angle

ANGLES = np.linspace(-3.1, 3.1, 63)


def numeric_beta_rate(cvt, phi, h=1e-6):
    return wrap_angle(cvt.beta(phi + h) - cvt.beta(phi - h)) / (2 * h)


@pytest.mark.parametrize("cvt", [Wheel(), TetrahedralCVT()], ids=["wheel", "tetrahedral"])
def test_beta_rate_matches_finite_differences(cvt):
    for phi in ANGLES:
        assert cvt.beta_rate(phi) == pytest.approx(numeric_beta_rate(cvt, phi), abs=1e-8)


def test_tetrahedral_tangent_map_eq_25_is_unit_and_antipodal():
    cvt = TetrahedralCVT()
    for phi in ANGLES:
        s, c = math.sin(phi), math.cos(phi)
        t = np.array([s - math.sqrt(2) * c, s + math.sqrt(2) * c]) / math.sqrt(2 + 2 * c * c)
        np.testing.assert_allclose(cvt.tangent(phi), t, atol=1e-15)
        assert np.linalg.norm(t) == pytest.approx(1.0)
        np.testing.assert_allclose(cvt.tangent(phi + math.pi), -t, atol=1e-12)


def test_tetrahedral_beta_rate_is_negative_unlike_printed_eq_26():
    """d beta/d phi = -sqrt2/(1 + cos^2 phi) (reading notes, item 1); the printed (26)
    uses +(1 + cos^2 phi)/sqrt2 for d phi/d beta, of the wrong sign."""
    cvt = TetrahedralCVT()
    for phi in ANGLES:
        derived = -math.sqrt(2) / (1 + math.cos(phi) ** 2)
        assert cvt.beta_rate(phi) == pytest.approx(derived, rel=1e-12)
        printed_dphi_dbeta = (1 + math.cos(phi) ** 2) / math.sqrt(2)
        assert printed_dphi_dbeta * cvt.beta_rate(phi) == pytest.approx(-1.0)
        # the steering rate for u = 1, kappa = 1 has the sign of d beta / d phi
        assert cvt.steering_rate(phi, 1.0, 1.0) < 0.0


def test_wheel_steering_rate_is_eq_22():
    cvt = Wheel()
    assert cvt.steering_rate(0.3, 2.0, 0.7) == pytest.approx(1.4)


@pytest.mark.parametrize("cvt", [Wheel(), TetrahedralCVT()], ids=["wheel", "tetrahedral"])
def test_steering_angle_inverts_the_tangent_map(cvt, rng):
    for _ in range(50):
        d = rng.normal(size=2)
        near = rng.uniform(-10, 10)
        phi = cvt.steering_angle(d, near=near)
        np.testing.assert_allclose(cvt.tangent(phi), d / np.linalg.norm(d), atol=1e-12)
        assert abs(phi - near) <= math.pi + 1e-12


def test_symbolic_cvt_derives_the_same_steering_law_as_the_tetrahedral_cvt():
    """A CVT given only by its tangent map gets d beta/d phi from that map."""
    phi = sp.Symbol("phi")
    x, y = sp.symbols("x y")
    s, c = sp.sin(phi), sp.cos(phi)
    tetra = SymbolicCVT(phi, (s - sp.sqrt(2) * c, s + sp.sqrt(2) * c), name="symbolic tetra")
    arch = Architecture(name="SymbolicTetra", task=[Coordinate(x, "m"), Coordinate(y, "m")],
                        couplings=[Coupling(tetra, (x, y))])
    generic = arch.kinematics().cvts[0]
    reference = TetrahedralCVT()
    for angle in ANGLES:
        assert generic.beta_rate(angle) == pytest.approx(reference.beta_rate(angle), rel=1e-12)
        np.testing.assert_allclose(generic.tangent(angle), reference.tangent(angle), atol=1e-14)
    d = np.array([0.3, -0.8])
    np.testing.assert_allclose(generic.tangent(generic.steering_angle(d)), d / np.linalg.norm(d), atol=1e-10)


def test_symbolic_cvt_may_use_the_architectures_parameters():
    """A tangent map t(phi; k) with a parameter k: the steering law follows k."""
    from cobotfmi.architecture import Parameter
    phi, k = sp.Symbol("phi"), sp.Symbol("k", positive=True)
    x, y = sp.symbols("x y")
    arch = Architecture(name="Elliptic", task=[Coordinate(x, "m"), Coordinate(y, "m")],
                        couplings=[Coupling(SymbolicCVT(phi, (sp.cos(phi), k * sp.sin(phi))), (x, y))],
                        parameters=[Parameter(k, 2.0, "1", "ratio")])
    for value in (0.5, 2.0):
        cvt = arch.kinematics({"k": value}).cvts[0]
        for angle in ANGLES[::7]:
            expected = value / (math.cos(angle) ** 2 + value**2 * math.sin(angle) ** 2)
            assert cvt.beta_rate(angle) == pytest.approx(expected, rel=1e-12)
            assert cvt.beta_rate(angle) == pytest.approx(numeric_beta_rate(cvt, angle), rel=1e-6)


def test_symbolic_cvt_with_an_undeclared_symbol_is_rejected():
    from cobotfmi.core.errors import ArchitectureError
    phi, q = sp.Symbol("phi"), sp.Symbol("q")
    x, y = sp.symbols("x y")
    arch = Architecture(name="Broken", task=[Coordinate(x, "m"), Coordinate(y, "m")],
                        couplings=[Coupling(SymbolicCVT(phi, (sp.cos(phi), q * sp.sin(phi))), (x, y))])
    with pytest.raises(ArchitectureError, match=r"tangent map of CVT 1 uses \['q'\]"):
        arch.kinematics()
