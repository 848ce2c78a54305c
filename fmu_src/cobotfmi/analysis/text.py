"""How the analysis report writes poles, ranges and vectors."""


def pole_text(poles):
    """'-2, -2' or '-1+2i, -1-2i': poles (1/m) to 4 significant digits."""
    parts = []
    for p in poles:
        p = complex(p)
        parts.append(f"{p.real:.4g}" if abs(p.imag) < 1e-12 else f"{p.real:.4g}{p.imag:+.4g}i")
    return ", ".join(parts)


def range_text(lo, hi):
    """'lo to hi' to 3 significant digits, or one number where the two agree."""
    return f"{lo:.3g}" if f"{lo:.3g}" == f"{hi:.3g}" else f"{lo:.3g} to {hi:.3g}"


def vector_text(v):
    """'(x1, x2, ...)' to 4 significant digits."""
    return "(" + ", ".join(f"{x:.4g}" for x in v) + ")"
