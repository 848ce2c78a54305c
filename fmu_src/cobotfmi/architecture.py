"""Declare a cobot architecture; derive its kinematics symbolically.

A new cobot is *declared*, not programmed: its task coordinates R, optionally its
joint coordinates q = L(R) (eq. 5), one coupling map r_i = M_i(q) per CVT (eq. 12),
the kind of each CVT, and its parameters. From that, sympy derives the Jacobians
J = dL/dR (eq. 6), dJ/dR (eq. 10), D_i = dM_i/dq (eq. 14), J_i = D_i J (eq. 16) and
the second-order terms T^T (dJ_i/dR) T of eq. (18), and prints them as plain Python
(math and numpy only): the generated module is what runs, in-process or inside an
FMU, and it needs no sympy.

Example
-------
>>> import sympy as sp
>>> from cobotfmi.architecture import Architecture, Coordinate, Coupling, Parameter
>>> from cobotfmi.core.cvt import Wheel
>>> x, y = sp.symbols("x y", real=True)
>>> unicycle = Architecture(
...     name="Unicycle",
...     task=[Coordinate(x, "m", "contact point x"), Coordinate(y, "m", "contact point y")],
...     couplings=[Coupling(Wheel("wheel"), [x, y])],
... )
>>> kinematics = unicycle.kinematics()
>>> kinematics.coupling_jacobians([0.0, 0.0]).tolist()
[[[1.0, 0.0], [0.0, 1.0]]]
"""

import hashlib
import importlib.util
import sys
import types
from dataclasses import dataclass, field
from pathlib import Path

import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from .core.cvt import TetrahedralCVT, Wheel
from .core.errors import ArchitectureError
from .core.kinematics import CobotKinematics


@dataclass(frozen=True)
class Coordinate:
    """A task or joint coordinate.

    Parameters
    ----------
    symbol : sympy.Symbol
    unit : str
        e.g. "m" or "rad".
    description : str
    expression : sympy expression, optional
        For a joint coordinate: its value q_j = L_j(R) in terms of the task symbols.
    """

    symbol: sp.Symbol
    unit: str
    description: str = ""
    expression: object = None


@dataclass(frozen=True)
class Parameter:
    """A geometric parameter of the architecture (an FMU parameter later).

    ``minimum``/``maximum`` bound the allowed values (inclusive); use
    :class:`Architecture` ``parameter_conditions`` for strict or joint conditions.
    """

    symbol: sp.Symbol
    default: float
    unit: str
    description: str = ""
    minimum: float | None = None
    maximum: float | None = None


@dataclass(frozen=True)
class SymbolicCVT:
    """A CVT given only by a symbolic tangent map t(phi) = (t1, t2).

    Its derivative, and so d beta / d phi and the steering rate, are derived from the
    map, so the steering law always matches the forward transformation.
    """

    phi: sp.Symbol
    tangent: tuple
    name: str = "cvt"
    coupling_unit: str = "rad"


@dataclass(frozen=True)
class Coupling:
    """One CVT and its coupling map r_i = M_i(q) (or M_i(R) without joints), eq. (12)."""

    cvt: object
    coordinates: tuple


def _calling_file():
    """The ``__file__`` of the first frame outside this module (the dataclass's
    generated ``__init__`` runs with this module's globals), if it is a .py file."""
    frame = sys._getframe(1)
    while frame is not None and frame.f_globals.get("__name__") == __name__:
        frame = frame.f_back
    path = frame.f_globals.get("__file__") if frame is not None else None
    return Path(path) if path and path.endswith(".py") else None


@dataclass
class Architecture:
    """A declared cobot architecture.

    Parameters
    ----------
    name : str
        A short name, usable as an identifier ("Jib", "Scooter").
    task : list of Coordinate
        The task coordinates R (n of them).
    couplings : list of Coupling
        One per CVT: the CVT model and its two coupling coordinates, as expressions
        of the joint symbols (or of the task symbols if no joints are declared).
    joints : list of Coordinate, optional
        The joint coordinates q, each with its expression L_j(R). Without joints the
        joint space is the task space (q = R).
    parameters : list of Parameter
    domain : list of (expression, message)
        Expressions of R and the parameters that must stay positive, with the message
        to show when they do not (e.g. the jib's x^2 + y^2 > 0).
    parameter_conditions : list of (expression, message)
        Expressions of the parameters alone that must be positive.
    length_unit : str
        Unit of task-space path length s (a task space that mixes m and rad counts
        1 rad as 1 unit; say so in ``description``).
    description : str
    """

    name: str
    task: list
    couplings: list
    joints: list | None = None
    parameters: list = field(default_factory=list)
    domain: list = field(default_factory=list)
    parameter_conditions: list = field(default_factory=list)
    length_unit: str = "m"
    description: str = ""

    def __post_init__(self):
        if not self.name.isidentifier():
            raise ArchitectureError(f"architecture name {self.name!r} must be an identifier")
        if len(self.task) < 2:
            raise ArchitectureError(f"{self.name}: the task space needs at least 2 coordinates")
        n = len(self.task)
        if len(self.couplings) < n - 1:
            raise ArchitectureError(
                f"{self.name}: {len(self.couplings)} CVT(s) cannot fix one allowed direction "
                f"in a {n}-dimensional task space; expected at least {n - 1}")
        for i, coupling in enumerate(self.couplings, start=1):
            if len(coupling.coordinates) != 2:
                raise ArchitectureError(f"{self.name}: coupling {i} needs 2 coordinates")
            if not isinstance(coupling.cvt, (Wheel, TetrahedralCVT, SymbolicCVT)):
                raise ArchitectureError(
                    f"{self.name}: CVT {i} is a {type(coupling.cvt).__name__}; expected a "
                    "Wheel, a TetrahedralCVT or a SymbolicCVT (whose map can be generated)")
        self._module = None
        self._declared_in = _calling_file()

    @property
    def declaring_file(self):
        """The Python file whose code declared this architecture (``cobots/jib.py``, a
        user's architecture file), or None; a file that only imports it is not one."""
        return self._declared_in

    # -- symbolic derivation ------------------------------------------------------

    @property
    def task_symbols(self):
        return [c.symbol for c in self.task]

    @property
    def joint_symbols(self):
        return [c.symbol for c in (self.joints or self.task)]

    def joint_expressions(self):
        """q = L(R) in terms of the task symbols."""
        if self.joints is None:
            return list(self.task_symbols)
        return [sp.sympify(c.expression) for c in self.joints]

    def coupling_expressions_in_joints(self):
        return [[sp.sympify(e) for e in c.coordinates] for c in self.couplings]

    def coupling_expressions(self):
        """r_i = M_i(L(R)) in terms of the task symbols."""
        substitution = dict(zip(self.joint_symbols, self.joint_expressions()))
        if self.joints is None:
            return self.coupling_expressions_in_joints()
        return [[e.subs(substitution) for e in pair] for pair in self.coupling_expressions_in_joints()]

    # -- code generation ----------------------------------------------------------

    def generated_source(self):
        """The plain-Python source of the kinematic-maps module for this architecture."""
        return _Generator(self).source()

    def source_hash(self):
        return hashlib.sha256(self.generated_source().encode()).hexdigest()[:10]

    def module_name(self):
        """A module name unique to this architecture's generated code."""
        return f"cobotfmi_gen_{self.name.lower()}_{self.source_hash()}"

    def maps(self):
        """The generated maps as a module object (compiled once, cached)."""
        if self._module is None:
            source = self.generated_source()
            module = types.ModuleType(self.module_name())
            module.__file__ = f"<generated {self.module_name()}>"
            exec(compile(source, module.__file__, "exec"), module.__dict__)
            self._module = module
        return self._module

    def write_module(self, directory):
        """Write the generated module into ``directory``; return its path."""
        path = Path(directory) / f"{self.module_name()}.py"
        path.write_text(self.generated_source())
        return path

    def kinematics(self, parameters=None):
        """A :class:`~cobotfmi.core.kinematics.CobotKinematics` for given parameter values."""
        return CobotKinematics(self.maps(), parameters)

    def parameter_defaults(self):
        return {str(p.symbol): float(p.default) for p in self.parameters}


class _Generator:
    """Prints an architecture's derived maps as a Python module."""

    def __init__(self, architecture):
        self.a = architecture
        self.printer = PythonCodePrinter({"fully_qualified_modules": True})
        n = len(architecture.task)
        self.R = sp.symbols(f"_R0:{n}", real=True)
        self.T = sp.symbols(f"_T0:{n}", real=True)
        N = len(architecture.joint_symbols)
        self.q = sp.symbols(f"_q0:{N}", real=True)
        self.P = sp.symbols(f"_p0:{max(len(architecture.parameters), 1)}", real=True)
        self.to_R = dict(zip(architecture.task_symbols, self.R))
        self.to_q = dict(zip(architecture.joint_symbols, self.q))
        self.to_P = {p.symbol: s for p, s in zip(architecture.parameters, self.P)}
        free = set()
        for pair in architecture.coupling_expressions():
            for e in pair:
                free |= e.free_symbols
        known = set(architecture.task_symbols) | set(self.to_P)
        unknown = free - known
        if unknown:
            raise ArchitectureError(
                f"{architecture.name}: the coupling maps use symbols {sorted(map(str, unknown))} "
                "that are neither task coordinates, joint coordinates nor parameters")

    def _function(self, name, arguments, expressions, shape):
        flat = [sp.sympify(e) for e in expressions]
        replacements, reduced = sp.cse(flat, symbols=sp.numbered_symbols("_c"), optimizations="basic")
        lines = [f"def {name}({', '.join(a for a, _ in arguments)}):"]
        for argument, symbols in arguments:
            if symbols:
                names = ", ".join(str(s) for s in symbols)
                lines.append(f"    {names}, = {argument}")
        for symbol, value in replacements:
            lines.append(f"    {symbol} = {self.printer.doprint(value)}")
        values = [repr(float(e)) if e.is_number else self.printer.doprint(e) for e in reduced]
        lines.append(f"    return {self._nest(values, shape)}")
        return "\n".join(lines) + "\n"

    @staticmethod
    def _nest(values, shape):
        if not shape:
            return values[0]
        if len(shape) == 1:
            inner = ", ".join(values)
            return f"({inner},)" if len(values) == 1 else f"({inner})"
        size = len(values) // shape[0]
        parts = [_Generator._nest(values[i * size:(i + 1) * size], shape[1:])
                 for i in range(shape[0])]
        return "(" + ", ".join(parts) + ("," if len(parts) == 1 else "") + ")"

    def _derivatives(self):
        """The maps and their derivatives as nested lists of sympy expressions."""
        a = self.a
        n, N, p = len(a.task), len(a.joint_symbols), len(a.couplings)
        R, T, q = self.R, self.T, self.q
        subs_RP = {**self.to_R, **self.to_P}
        L = [e.subs(subs_RP) for e in a.joint_expressions()]
        J = [[sp.diff(L[i], R[j]) for j in range(n)] for i in range(N)]
        dJ = [[[sp.diff(J[i][j], R[k]) for k in range(n)] for j in range(n)] for i in range(N)]
        M_q = [[e.subs({**self.to_q, **self.to_P}) for e in pair]
               for pair in a.coupling_expressions_in_joints()]
        D = [[[sp.diff(M_q[i][r], q[c]) for c in range(N)] for r in range(2)] for i in range(p)]
        dD = [[[[sp.diff(D[i][r][c], q[k]) for k in range(N)] for c in range(N)] for r in range(2)]
              for i in range(p)]
        r = [[e.subs(subs_RP) for e in pair] for pair in a.coupling_expressions()]
        Ji = [[[sp.diff(r[i][c], R[j]) for j in range(n)] for c in range(2)] for i in range(p)]
        Hi = [[[[sp.diff(Ji[i][c][j], R[k]) for k in range(n)] for j in range(n)]
               for c in range(2)] for i in range(p)]
        h = [[sum(Hi[i][c][j][k] * T[j] * T[k] for j in range(n) for k in range(n))
              for c in range(2)] for i in range(p)]
        domain = [sp.sympify(e).subs(subs_RP) for e, _ in a.domain] or [sp.Integer(1)]
        conditions = [sp.sympify(e).subs(self.to_P) for e, _ in a.parameter_conditions] or [sp.Integer(1)]
        return dict(L=L, J=J, dJ=dJ, D=D, dD=dD, r=r, Ji=Ji, Hi=Hi, h=h, domain=domain,
                    conditions=conditions)

    def _header(self):
        """The generated module's docstring and constants, as lines."""
        a = self.a
        return [
            f'"""Kinematic maps of the {a.name} cobot, generated by cobotfmi.architecture.',
            "",
            "Do not edit: derived symbolically from the architecture declaration.",
            '"""',
            "import math",
            "",
            f"NAME = {a.name!r}",
            f"TASK_DIMENSION = {len(a.task)}",
            f"JOINT_DIMENSION = {len(a.joint_symbols)}",
            f"CVT_COUNT = {len(a.couplings)}",
            f"LENGTH_UNIT = {a.length_unit!r}",
            f"DESCRIPTION = {a.description!r}",
            "TASK_COORDINATES = " + repr(tuple((str(c.symbol), c.unit, c.description) for c in a.task)),
            "JOINT_COORDINATES = " + repr(tuple((str(c.symbol), c.unit, c.description)
                                              for c in (a.joints or a.task))),
            "PARAMETERS = " + repr(tuple((str(x.symbol), float(x.default), x.unit, x.description,
                                          x.minimum, x.maximum) for x in a.parameters)),
            "DOMAIN = " + repr(tuple(m for _, m in a.domain) or ("always",)),
            "PARAMETER_CONDITIONS = " + repr(tuple(m for _, m in a.parameter_conditions) or ("always",)),
            "",
        ]

    def _cvts(self, args_P):
        """The tangent-map functions of symbolic CVTs, and the ``CVTS`` specifications."""
        a = self.a
        functions, specs = [], []
        phi = sp.Symbol("_phi", real=True)
        for i, coupling in enumerate(a.couplings):
            cvt = coupling.cvt
            if isinstance(cvt, Wheel):
                specs.append(f"('wheel', {cvt.name!r}, 'm')")
            elif isinstance(cvt, TetrahedralCVT):
                specs.append(f"('tetrahedral', {cvt.name!r}, 'rad')")
            else:
                t = [sp.sympify(e).subs({cvt.phi: phi, **self.to_P}) for e in cvt.tangent]
                stray = set().union(*(e.free_symbols for e in t)) - {phi} - set(self.P)
                if stray:
                    raise ArchitectureError(
                        f"{a.name}: the tangent map of CVT {i + 1} uses {sorted(map(str, stray))}; "
                        "expected only its steering angle and the architecture's parameters")
                dt = [sp.diff(e, phi) for e in t]
                arguments = [("_phi", ()), args_P]
                functions.append(self._function(f"_cvt{i}_tangent", arguments, t, (2,)))
                functions.append(self._function(f"_cvt{i}_tangent_derivative", arguments, dt, (2,)))
                specs.append(f"('tangent_map', {cvt.name!r}, {cvt.coupling_unit!r}, "
                             f"_cvt{i}_tangent, _cvt{i}_tangent_derivative)")
        return functions, specs

    def source(self):
        """The generated module's source text."""
        a = self.a
        n, N, p = len(a.task), len(a.joint_symbols), len(a.couplings)
        d = self._derivatives()

        def flat(nested):
            if isinstance(nested, list):
                return [x for item in nested for x in flat(item)]
            return [nested]

        args_R = [("R", self.R), ("p", self.P if a.parameters else ())]
        args_q = [("q", self.q), args_R[1]]
        functions, cvt_specs = self._cvts(args_R[1])
        parts = self._header() + functions + [
            self._function("joint_map", args_R, d["L"], (N,)),
            self._function("joint_jacobian", args_R, flat(d["J"]), (N, n)),
            self._function("joint_jacobian_derivative", args_R, flat(d["dJ"]), (N, n, n)),
            self._function("transmission", args_q, flat(d["D"]), (p, 2, N)),
            self._function("transmission_derivative", args_q, flat(d["dD"]), (p, 2, N, N)),
            self._function("coupling_map", args_R, flat(d["r"]), (p, 2)),
            self._function("coupling_jacobians", args_R, flat(d["Ji"]), (p, 2, n)),
            self._function("coupling_hessians", args_R, flat(d["Hi"]), (p, 2, n, n)),
            self._function("coupling_second_terms", [args_R[0], ("T", self.T), args_R[1]],
                           flat(d["h"]), (p, 2)),
            self._function("domain_margins", args_R, d["domain"], (len(d["domain"]),)),
            self._function("parameter_margins", [args_R[1]], d["conditions"], (len(d["conditions"]),)),
            "CVTS = (" + ", ".join(cvt_specs) + ("," if len(cvt_specs) == 1 else "") + ")",
            "",
        ]
        return "\n".join(parts)


def load_architecture(path):
    """Load a user's architecture from a Python file that defines ``ARCHITECTURE``.

    Raises
    ------
    ArchitectureError
        If the file does not exist or does not define an :class:`Architecture`.
    """
    path = Path(path)
    if not path.is_file():
        raise ArchitectureError(f"architecture file {path} does not exist")
    name = f"cobotfmi_user_{path.stem}_{hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:8]}"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    architecture = getattr(module, "ARCHITECTURE", None)
    if not isinstance(architecture, Architecture):
        raise ArchitectureError(
            f"{path} must define ARCHITECTURE = cobotfmi.Architecture(...); found "
            f"{type(architecture).__name__}")
    return architecture, module
