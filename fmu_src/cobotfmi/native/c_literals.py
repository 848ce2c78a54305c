"""C literals for generated sources: exact doubles and escaped UTF-8 strings."""

import math

__all__ = ["c_double", "c_string"]


def c_double(x):
    """An exact C double literal."""
    if math.isinf(x):
        return "HUGE_VAL" if x > 0 else "(-HUGE_VAL)"
    if math.isnan(x):
        raise ValueError("NaN has no place in a variable table")
    text = repr(float(x))
    return text if ("." in text or "e" in text or "n" in text) else text + ".0"


def c_string(text):
    """A C string literal (UTF-8 bytes, escaped)."""
    out = []
    for byte in text.encode("utf-8"):
        ch = chr(byte)
        if ch in '"\\':
            out.append("\\" + ch)
        elif 32 <= byte < 127:
            out.append(ch)
        else:
            out.append(f"\\{byte:03o}")
    return '"' + "".join(out) + '"'
