"""Scooter (paper section IV-B, Fig. 3): a body carried by three steered wheels.

Task space R = (x, y, theta) of body A (m, m, rad). The joints are the wheel
centres P_i: eq. (47), x_i = x + l_i1 cos theta - l_i2 sin theta,
y_i = y + l_i1 sin theta + l_i2 cos theta, with (l_i1, l_i2) the position of P_i in
the body frame (m). Coupling space Sigma_i = (x_i, y_i); the steering angle phi_i is
the wheel heading in the fixed frame (eq. 20; reading notes, item 8: a steering
motor on the body sees phi_i - theta).

Three wheels for a three-dimensional task space make Scooter redundant (reading
notes, item 5): its allowed direction is the null vector of the stacked wheel
constraints, and their smallest singular value measures how far the wheels are from
agreeing on one centre of rotation. The path length in this task space counts one
radian of theta as one metre.
"""

import math

import sympy as sp

from ..architecture import Architecture, Coordinate, Coupling, Parameter
from ..core.cvt import Wheel

x, y, theta = sp.symbols("x y theta", real=True)
l = [[sp.Symbol(f"l_{i}{k}", real=True) for k in (1, 2)] for i in (1, 2, 3)]
joint_symbols = [sp.Symbol(f"{c}_{i}", real=True) for i in (1, 2, 3) for c in ("x", "y")]

#: Default wheel positions l_i = 0.5 (cos 2 pi (i-1)/3, sin 2 pi (i-1)/3) m: the project's
#: choice for the scooter-helix scenario (the paper does not give Scooter's l_i).
DEFAULT_WHEEL_POSITIONS = [(0.5 * math.cos(2 * math.pi * i / 3), 0.5 * math.sin(2 * math.pi * i / 3))
                           for i in range(3)]

joints = []
for i in range(3):
    (l1, l2) = l[i]
    joints.append(Coordinate(joint_symbols[2 * i], "m", f"x coordinate of wheel centre P_{i + 1}",
                             x + l1 * sp.cos(theta) - l2 * sp.sin(theta)))
    joints.append(Coordinate(joint_symbols[2 * i + 1], "m", f"y coordinate of wheel centre P_{i + 1}",
                             y + l1 * sp.sin(theta) + l2 * sp.cos(theta)))

parameters = []
for i in range(3):
    for k in range(2):
        parameters.append(Parameter(l[i][k], DEFAULT_WHEEL_POSITIONS[i][k], "m",
                                    f"body-frame {'xy'[k]} coordinate l_{i + 1}{k + 1} of wheel "
                                    f"axis P_{i + 1}"))

conditions = []
for i in range(3):
    for j in range(i + 1, 3):
        conditions.append((
            (l[i][0] - l[j][0]) ** 2 + (l[i][1] - l[j][1]) ** 2,
            f"wheels {i + 1} and {j + 1} coincide (l_{i + 1} = l_{j + 1}); expected three "
            "distinct wheel positions"))

SCOOTER = Architecture(
    name="Scooter",
    task=[Coordinate(x, "m", "x coordinate of the body centre A_alpha"),
          Coordinate(y, "m", "y coordinate of the body centre A_alpha"),
          Coordinate(theta, "rad", "body orientation")],
    joints=joints,
    couplings=[Coupling(Wheel(f"wheel {i + 1}"), (joint_symbols[2 * i], joint_symbols[2 * i + 1]))
               for i in range(3)],
    parameters=parameters,
    parameter_conditions=conditions,
    length_unit="m",
    description="Three-wheeled cobot Scooter; path length counts 1 rad of theta as 1 m.",
)
