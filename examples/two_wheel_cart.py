"""A cobot of your own: a cart carried by two steered wheels.

Task space R = (x, y, theta) of the cart body (m, m, rad), like Scooter, but with only
two wheels, at (+a, 0) and (-a, 0) in the body frame: two CVTs for a three-dimensional
task space, so the cart is *not* redundant and its allowed direction is the cofactor
(null) vector of its two wheel constraints. It is singular only when both wheel
axes lie along the line joining the wheels.

Run it:  cobot-fmi run examples/two_wheel_cart.py:cart-circle --out results
"""

import math

import sympy as sp

from cobotfmi import Architecture, Coordinate, Coupling, Parameter, Scenario, Wheel

x, y, theta = sp.symbols("x y theta", real=True)
a = sp.Symbol("a", positive=True)

ARCHITECTURE = Architecture(
    name="TwoWheelCart",
    task=[Coordinate(x, "m", "x of the cart centre"),
          Coordinate(y, "m", "y of the cart centre"),
          Coordinate(theta, "rad", "cart orientation")],
    # No joint space: the coupling coordinates are given directly in task coordinates.
    couplings=[
        Coupling(Wheel("front wheel"), (x + a * sp.cos(theta), y + a * sp.sin(theta))),
        Coupling(Wheel("rear wheel"), (x - a * sp.cos(theta), y - a * sp.sin(theta))),
    ],
    parameters=[Parameter(a, 0.4, "m", "half the wheel base", minimum=1e-6)],
    length_unit="m",
    description="Cart on two steered wheels; path length counts 1 rad as 1 m.",
)

SCENARIOS = {
    "cart-circle": Scenario(
        name="cart-circle",
        description="The cart drives round a circle of radius 2 m while turning with it.",
        architecture=ARCHITECTURE,
        R0=[2.3, 0.0, math.pi / 2],
        phi0=[math.pi / 2, math.pi / 2],
        path={"type": "helix", "center": [0.0, 0.0, math.pi / 2], "radius": 2.0,
              "rise_per_radian": 1.0},
        operator={"type": "constant", "speed": 1.0},
        duration=12.0,
        figures=("error", "task3d", "coupling"),
    ),
}
