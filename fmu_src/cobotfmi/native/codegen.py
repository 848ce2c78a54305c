"""C source of one architecture's kinematic maps (``arch_maps.c``), for native FMUs.

The same sympy derivation as :class:`cobotfmi.architecture._Generator` (the same
expressions, the same per-function common-subexpression elimination, the same
internal symbol names, so sympy orders every sum and product the same way), printed
as C99 instead of Python: the C runtime (``native/runtime/cobot_kinematics.c``) then
evaluates every map in the same floating-point order as the generated Python module.
The functions and tables have the fixed names declared in
``native/runtime/cobot_arch.h`` (one architecture per FMU). Array layouts are the
row-major flattening of the Python tuples: J[i][j] is ``J[i * n + j]``, and so on.

Only sympy and printing here; the generated C needs libm alone.
"""

import math

import sympy as sp
from sympy.printing.c import C99CodePrinter

from ..architecture import SymbolicCVT, _Generator
from ..core.cvt import TetrahedralCVT, Wheel
from .c_literals import c_double, c_string

#: CVT kinds, as ``COBOT_CVT_*`` in cobot_arch.h.
CVT_KINDS = {"wheel": 0, "tetrahedral": 1, "tangent_map": 2}

_MATH_MACROS = """\
/* sympy prints some constants as the POSIX math macros, which strict C99 lacks */
#ifndef M_E
#define M_E 2.718281828459045235360287471352662498
#endif
#ifndef M_LOG2E
#define M_LOG2E 1.442695040888963407359924681001892137
#endif
#ifndef M_LOG10E
#define M_LOG10E 0.434294481903251827651128918916605082
#endif
#ifndef M_LN2
#define M_LN2 0.693147180559945309417232121458176568
#endif
#ifndef M_LN10
#define M_LN10 2.302585092994045684017991454684364208
#endif
#ifndef M_PI
#define M_PI 3.141592653589793238462643383279502884
#endif
#ifndef M_PI_2
#define M_PI_2 1.570796326794896619231321691639751442
#endif
#ifndef M_PI_4
#define M_PI_4 0.785398163397448309615660845819875721
#endif
#ifndef M_1_PI
#define M_1_PI 0.318309886183790671537767526745028724
#endif
#ifndef M_2_PI
#define M_2_PI 0.636619772367581343075535053490057448
#endif
#ifndef M_2_SQRTPI
#define M_2_SQRTPI 1.128379167095512573896158903121545172
#endif
#ifndef M_SQRT2
#define M_SQRT2 1.414213562373095048801688724209698079
#endif
#ifndef M_SQRT1_2
#define M_SQRT1_2 0.707106781186547524400844362104849039
#endif
"""


class _Printer(C99CodePrinter):
    """C99 printer that renames the generator's internal symbols (``_R0``, ``_c3``:
    reserved identifiers in C) to ``v_R0``, ``v_c3``, *after* sympy has ordered the
    terms by the original names, so the order of operations matches the Python."""

    def _print_Symbol(self, expr):
        name = expr.name
        return "v" + name if name.startswith("_") else super()._print_Symbol(expr)

    def _print_Integer(self, expr):
        # beyond int range an integer literal would overflow; Python converts it to float
        if abs(int(expr)) >= 2**31:
            return c_double(float(expr))
        return super()._print_Integer(expr)

    def _print_Pow(self, expr, rational=False):
        # As PythonCodePrinter: x**(1/2) -> sqrt(x), x**(-1/2) -> 1/sqrt(x) (not pow)
        if expr.exp == sp.S.Half:
            return f"sqrt({self._print(expr.base)})"
        if expr.exp == -sp.S.Half:
            return f"1.0/sqrt({self._print(expr.base)})"
        return super()._print_Pow(expr)


class _CGenerator(_Generator):
    """Prints an architecture's derived maps as C (see the module docstring)."""

    def __init__(self, architecture):
        super().__init__(architecture)
        self.c_printer = _Printer()

    def _c_function(self, name, arguments, expressions):
        """One C function: ``void name(<const double *arg>..., double *out)``.

        ``arguments`` is a list of (C parameter, its symbols); scalar arguments
        (like ``phi``) have the symbol itself instead of a tuple.
        """
        signature, lines = self._c_body(arguments, expressions)
        body = [f"void {name}({', '.join(signature + ['double *out'])})", "{"]
        body += [f"    (void){a};" for a, _ in arguments]
        body += lines
        body.append("}")
        return "\n".join(body) + "\n"

    def _c_pair(self, name, arguments, first, second):
        """``void name(<const double *arg>..., double *out1, double *out2)``: two maps of
        the same arguments in one function, each in its own block exactly as
        :meth:`_c_function` prints it alone (its own common subexpressions, so the same
        operations), so that the compiler evaluates what they share (sin, cos) once."""
        (out1, expressions1), (out2, expressions2) = first, second
        signature, lines1 = self._c_body(arguments, expressions1)
        _, lines2 = self._c_body(arguments, expressions2)
        outputs = [f"double *COBOT_RESTRICT {out1}", f"double *COBOT_RESTRICT {out2}"]  # no alias
        body = [f"void {name}({', '.join(signature + outputs)})", "{"]
        body += [f"    (void){a};" for a, _ in arguments]
        for out, lines in ((out1, lines1), (out2, lines2)):
            body += ["    {", f"        double *out = {out};"] + ["    " + x for x in lines] + ["    }"]
        body.append("}")
        return "\n".join(body) + "\n"

    def _c_body(self, arguments, expressions):
        """(C parameters, lines of the body writing ``out[k]``) of :meth:`_c_function`."""
        flat = [sp.sympify(e) for e in expressions]
        replacements, reduced = sp.cse(flat, symbols=sp.numbered_symbols("_c"), optimizations="basic")
        used = set()
        for _, value in replacements:
            used |= value.free_symbols
        for e in reduced:
            used |= e.free_symbols
        signature = []
        lines = []
        for argument, symbols in arguments:
            if isinstance(symbols, sp.Symbol):
                signature.append(f"double {argument}")
                if symbols in used:
                    lines.append(f"    const double {self.c_printer.doprint(symbols)} = {argument};")
                continue
            signature.append(f"const double *{argument}")
            for k, s in enumerate(symbols):
                if s in used:
                    lines.append(f"    const double {self.c_printer.doprint(s)} = {argument}[{k}];")
        for symbol, value in replacements:
            lines.append(f"    const double {self.c_printer.doprint(symbol)} = {self.c_printer.doprint(value)};")
        for k, e in enumerate(reduced):
            value = c_double(float(e)) if e.is_number else self.c_printer.doprint(e)
            lines.append(f"    out[{k}] = {value};")
        return signature, lines

    def _cvt_functions(self):
        """Tangent maps of the symbolic CVTs and the dispatchers over all CVTs."""
        a = self.a
        phi = sp.Symbol("_phi", real=True)
        args_P = ("p", self.P if a.parameters else ())
        functions, kinds, cases, derivative_cases = [], [], [], []
        for i, coupling in enumerate(a.couplings):
            cvt = coupling.cvt
            if isinstance(cvt, Wheel):
                kinds.append(("wheel", cvt.name, "m"))
                continue
            if isinstance(cvt, TetrahedralCVT):
                kinds.append(("tetrahedral", cvt.name, "rad"))
                continue
            assert isinstance(cvt, SymbolicCVT)
            t = [sp.sympify(e).subs({cvt.phi: phi, **self.to_P}) for e in cvt.tangent]
            dt = [sp.diff(e, phi) for e in t]
            arguments = [("phi", phi), args_P]
            functions.append(self._c_function(f"cobot_arch_cvt{i}_tangent", arguments, t))
            functions.append(self._c_function(f"cobot_arch_cvt{i}_tangent_derivative", arguments, dt))
            kinds.append(("tangent_map", cvt.name, cvt.coupling_unit))
            cases.append(f"    case {i}: cobot_arch_cvt{i}_tangent(phi, p, out); return;")
            derivative_cases.append(
                f"    case {i}: cobot_arch_cvt{i}_tangent_derivative(phi, p, out); return;")
        for name, body in (("cobot_arch_cvt_tangent", cases),
                           ("cobot_arch_cvt_tangent_derivative", derivative_cases)):
            functions.append("\n".join([
                f"void {name}(int i, double phi, const double *p, double *out)", "{",
                "    (void)phi; (void)p;",
                "    switch (i) {", *body, "    default: break;", "    }",
                "    out[0] = 0.0;", "    out[1] = 0.0;", "}", ""]))
        return functions, kinds

    def _tables(self, kinds, domain_count, condition_count):
        a = self.a
        n, N, p = len(a.task), len(a.joint_symbols), len(a.couplings)

        def array(ctype, name, values, pad):
            return f"const {ctype} {name}[] = {{{', '.join(list(values) + [pad])}}};"

        params = a.parameters
        return [
            f"const char cobot_arch_name[] = {c_string(a.name)};",
            f"const char cobot_arch_length_unit[] = {c_string(a.length_unit)};",
            f"const int cobot_arch_task_dimension = {n};",
            f"const int cobot_arch_joint_dimension = {N};",
            f"const int cobot_arch_cvt_count = {p};",
            f"const int cobot_arch_parameter_count = {len(params)};",
            f"const int cobot_arch_domain_count = {domain_count};",
            f"const int cobot_arch_parameter_condition_count = {condition_count};",
            "/* every table has one trailing entry so that none is empty */",
            array("int", "cobot_arch_cvt_kinds", [str(CVT_KINDS[k]) for k, _, _ in kinds], "-1"),
            array("char *const", "cobot_arch_cvt_names", [c_string(x) for _, x, _ in kinds], "0"),
            array("char *const", "cobot_arch_cvt_coupling_units",
                  [c_string(u) for _, _, u in kinds], "0"),
            array("char *const", "cobot_arch_parameter_names",
                  [c_string(str(x.symbol)) for x in params], "0"),
            array("char *const", "cobot_arch_parameter_units", [c_string(x.unit) for x in params], "0"),
            array("double", "cobot_arch_parameter_defaults",
                  [c_double(x.default) for x in params], "0.0"),
            array("int", "cobot_arch_parameter_has_minimum",
                  ["1" if x.minimum is not None else "0" for x in params], "0"),
            array("double", "cobot_arch_parameter_minimum",
                  [c_double(x.minimum) if x.minimum is not None else "0.0" for x in params], "0.0"),
            array("int", "cobot_arch_parameter_has_maximum",
                  ["1" if x.maximum is not None else "0" for x in params], "0"),
            array("double", "cobot_arch_parameter_maximum",
                  [c_double(x.maximum) if x.maximum is not None else "0.0" for x in params], "0.0"),
            array("char *const", "cobot_arch_domain_messages",
                  [c_string(m) for _, m in a.domain] or [c_string("always")], "0"),
            array("char *const", "cobot_arch_parameter_condition_messages",
                  [c_string(m) for _, m in a.parameter_conditions] or [c_string("always")], "0"),
            "",
        ]

    def c_source(self):
        a = self.a
        d = self._derivatives()
        R, T, q, P = self.R, self.T, self.q, self.P
        args_P = ("p", P if a.parameters else ())
        args_R = [("R", R), args_P]

        def flat(nested):
            if isinstance(nested, list):
                return [x for item in nested for x in flat(item)]
            return [nested]

        cvt_functions, kinds = self._cvt_functions()
        parts = [
            f"/* Kinematic maps of the {a.name} cobot, generated by cobotfmi.native.codegen.",
            " * Do not edit: derived symbolically from the architecture declaration. */",
            "#include <math.h>",
            '#include "cobot_arch.h"',
            "",
            _MATH_MACROS,
        ]
        parts += self._tables(kinds, len(d["domain"]), len(d["conditions"]))
        parts += cvt_functions
        parts += [
            self._c_function("cobot_arch_joint_map", args_R, d["L"]),
            self._c_function("cobot_arch_joint_jacobian", args_R, flat(d["J"])),
            self._c_function("cobot_arch_joint_jacobian_derivative", args_R, flat(d["dJ"])),
            self._c_function("cobot_arch_transmission", [("q", q), args_P], flat(d["D"])),
            self._c_function("cobot_arch_transmission_derivative", [("q", q), args_P], flat(d["dD"])),
            self._c_function("cobot_arch_coupling_map", args_R, flat(d["r"])),
            self._c_function("cobot_arch_coupling_jacobians", args_R, flat(d["Ji"])),
            self._c_function("cobot_arch_coupling_hessians", args_R, flat(d["Hi"])),
            self._c_function("cobot_arch_coupling_second_terms", [("R", R), ("T", T), args_P],
                             flat(d["h"])),
            self._c_function("cobot_arch_domain_margins", args_R, d["domain"]),
            self._c_function("cobot_arch_parameter_margins", [args_P], d["conditions"]),
            self._c_pair("cobot_arch_joint_map_and_coupling_jacobians", args_R,
                         ("q", d["L"]), ("Ji", flat(d["Ji"]))),
        ]
        return "\n".join(parts)


def architecture_c_source(architecture):
    """The C source (``arch_maps.c``) of an :class:`~cobotfmi.architecture.Architecture`'s
    kinematic maps, with the names declared in ``native/runtime/cobot_arch.h``.

    Raises
    ------
    ArchitectureError
        As :meth:`Architecture.generated_source` does, for an inconsistent declaration.
    """
    architecture.generated_source()  # the Python generator's checks (stray symbols, ...)
    return _CGenerator(architecture).c_source()
