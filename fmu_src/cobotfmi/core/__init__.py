"""Numpy-only core of cobotfmi: the mathematics of Gillespie, Colgate and Peshkin,
"A General Framework for Cobot Control" (IEEE Trans. Robotics and Automation, 2001).

Everything in this subpackage imports nothing but numpy and the standard library,
and uses only relative imports, so that a copy of it can travel inside an FMU under
another top-level name. Design notes: ``docs/core.md``.

Modules
-------
errors      Exception types (all subclass ValueError).
geometry    Input checks; unit tangents and curvature vectors of curves, eqs. (1)-(3), (8);
            the signed curvature of a planar curve, eq. (19).
transforms  Tangent and curvature transformations between task, joint and coupling spaces,
            eqs. (7), (9), (10), (14)-(18), (27)-(31), (33).
cvt         CVT models in steering space: the wheel, eqs. (19)-(22), the tetrahedral CVT,
            eqs. (23)-(26), and a CVT given by its tangent map alone.
kinematics  A cobot at run time: generated kinematic maps plus its CVTs.
paths       Pre-planned paths S_P parameterised by arc length s_p.
controller  The path-following law, eqs. (34)-(40).
loop        The steering law and the cobot's motion: the two halves of Fig. 7.
components  The same as co-simulation components (what the FMUs wrap).
operator    Models of the human operator: the path speed s_dot(t), and the forces of
            force-driven cobots (constant, table, the hand model).
force       Force-driven cobots: task inertia, the energy state, free mode.
walls       Virtual walls: signed distance, anticipation, the free/contact mode machine.
perturbation Plant perturbations the controller does not know about: geometry
            error, sideslip, counter-based seeded sensor noise.
"""
