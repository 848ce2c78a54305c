"""The unicycle cobot: one steered wheel; task space (x, y) of its contact point.

q = R, r_1 = (x, y), so J = J_1 = I and T = t_1(phi) = (cos phi, sin phi).
"""

import sympy as sp

from ..architecture import Architecture, Coordinate, Coupling
from ..core.cvt import Wheel

x, y = sp.symbols("x y", real=True)

UNICYCLE = Architecture(
    name="Unicycle",
    task=[Coordinate(x, "m", "x coordinate of the wheel contact point"),
          Coordinate(y, "m", "y coordinate of the wheel contact point")],
    couplings=[Coupling(Wheel("wheel"), (x, y))],
    description="A single steered wheel rolling on a plane (the paper's summary).",
)
