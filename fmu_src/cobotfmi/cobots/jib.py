"""The jib cobot (paper section IV-A, Fig. 1): one tetrahedral CVT.

Task space R = (x, y), the cart C in the plane (m). Joint space q = (r, theta),
eq. (41): r = sqrt(x^2 + y^2) (m), theta = atan2(y, x) (rad). Coupling space of
the one CVT: the drive-roller angles r_1 = (theta_1, theta_2) = (r/rho, theta).

The paper's text couples the first roller to theta and the second to r, but its
transmission matrix (44), D_1 = diag(1/rho, 1), says theta_1 = r/rho and
theta_2 = theta; this declaration follows (44) (reading notes, item 3). The
Jacobian (43), the Hessians (46) and D_1 are derived from these maps, and the tests
compare them with the printed ones.
"""

import sympy as sp

from ..architecture import Architecture, Coordinate, Coupling, Parameter
from ..core.cvt import TetrahedralCVT

x, y = sp.symbols("x y", real=True)
r, theta = sp.symbols("r theta", real=True)
rho = sp.Symbol("rho", positive=True)

JIB = Architecture(
    name="Jib",
    task=[Coordinate(x, "m", "x coordinate of the cart C"),
          Coordinate(y, "m", "y coordinate of the cart C")],
    joints=[Coordinate(r, "m", "distance of the cart from the boom axis P", sp.sqrt(x**2 + y**2)),
            Coordinate(theta, "rad", "boom angle from the x axis", sp.atan2(y, x))],
    couplings=[Coupling(TetrahedralCVT("CVT"), (r / rho, theta))],
    parameters=[Parameter(rho, 1.0, "m/rad", "cable-drive ratio: cart travel per drive-roller "
                          "angle theta_1 = r/rho", minimum=1e-9)],
    domain=[(x**2 + y**2, "the cart is on the boom axis P (r = 0), where theta = atan2(y, x) "
                          "is undefined; expected r = sqrt(x^2 + y^2) > 0")],
    description="Jib crane with a tetrahedral CVT coupling the cart travel r to the boom angle theta.",
)
