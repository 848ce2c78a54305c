"""Units of FMI variables: their SI base units and the ``<UnitDefinitions>`` element,
and the exact text form of real numbers in FMI and SSP XML."""

from __future__ import annotations

import math
import re
from typing import Iterable, Optional
from xml.etree.ElementTree import Element, SubElement


def format_real(value: float) -> str:
    """Format a float for FMI and SSP XML (xs:double lexical space): the shortest text
    that reads back as the same double, without a trailing ".0" (``-100``, ``0.25``)."""
    value = float(value)
    if math.isnan(value):
        return "NaN"
    if math.isinf(value):
        return "INF" if value > 0 else "-INF"
    text = repr(value)
    return text[:-2] if text.endswith(".0") else text



#: Exponent attributes of ``<BaseUnit>`` in FMI 2.0, in schema order.
BASE_UNIT_EXPONENTS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

# symbol -> (exponents of the SI base units, factor to the base unit)
_UNIT_SYMBOLS: dict[str, tuple[dict[str, int], float]] = {
    "m": ({"m": 1}, 1.0),
    "mm": ({"m": 1}, 1e-3),
    "cm": ({"m": 1}, 1e-2),
    "km": ({"m": 1}, 1e3),
    "s": ({"s": 1}, 1.0),
    "ms": ({"s": 1}, 1e-3),
    "min": ({"s": 1}, 60.0),
    "h": ({"s": 1}, 3600.0),
    "kg": ({"kg": 1}, 1.0),
    "g": ({"kg": 1}, 1e-3),
    "A": ({"A": 1}, 1.0),
    "K": ({"K": 1}, 1.0),
    "mol": ({"mol": 1}, 1.0),
    "cd": ({"cd": 1}, 1.0),
    "rad": ({"rad": 1}, 1.0),
    "deg": ({"rad": 1}, math.pi / 180.0),
    "N": ({"kg": 1, "m": 1, "s": -2}, 1.0),
    "J": ({"kg": 1, "m": 2, "s": -2}, 1.0),
    "W": ({"kg": 1, "m": 2, "s": -3}, 1.0),
    "Pa": ({"kg": 1, "m": -1, "s": -2}, 1.0),
    "Hz": ({"s": -1}, 1.0),
    "V": ({"kg": 1, "m": 2, "s": -3, "A": -1}, 1.0),
}

_UNIT_FACTOR_RE = re.compile(r"^([A-Za-z]+)(-?[0-9]+)?$")


def base_unit_of(unit: str) -> Optional[tuple[dict[str, int], float]]:
    """Express a unit string in SI base units, if it is understood.

    The syntax is the Modelica/FMI unit syntax restricted to what the project
    needs: factors joined by ``.``, integer exponents written after the symbol
    (``m2``, ``s-1``), and at most one ``/`` followed by a single factor or a
    parenthesised product, e.g. ``"m/s2"``, ``"N.m/rad"``, ``"kg.m2"``,
    ``"1/s"``, ``"kg/(m.s2)"``.  ``"1"`` is dimensionless.

    Parameters
    ----------
    unit : str
        Unit string as written in the ``unit`` attribute.

    Returns
    -------
    tuple of (dict, float) or None
        ``(exponents, factor)`` with the non-zero exponents of
        :data:`BASE_UNIT_EXPONENTS` and the factor such that
        ``value_in_base_units = factor * value``; ``None`` if the string
        contains an unknown symbol or cannot be parsed (the unit is then
        declared without ``<BaseUnit>``, which FMI 2.0 allows).
    """
    text = unit.strip()
    if not text:
        return None
    numerator, slash, denominator = text.partition("/")
    if "/" in denominator:
        return None
    denominator = denominator.strip()
    if denominator.startswith("(") and denominator.endswith(")"):
        denominator = denominator[1:-1]
    elif slash and "." in denominator:
        return None  # "a/b.c" is ambiguous; require "a/(b.c)"
    exponents: dict[str, int] = {}
    factor = 1.0
    for part, sign in ((numerator, 1), (denominator, -1)):
        if sign < 0 and not slash:
            continue
        part = part.strip()
        if part == "1":
            continue
        for token in part.split("."):
            match = _UNIT_FACTOR_RE.match(token.strip())
            if match is None or match.group(1) not in _UNIT_SYMBOLS:
                return None
            power = sign * int(match.group(2) or 1)
            dims, scale = _UNIT_SYMBOLS[match.group(1)]
            factor *= scale ** power
            for dim, exp in dims.items():
                exponents[dim] = exponents.get(dim, 0) + exp * power
    return {d: e for d, e in exponents.items() if e != 0}, factor


def unit_definitions_element(units: Iterable[str]) -> Element:
    """Build the ``<UnitDefinitions>`` element for a set of unit names.

    Parameters
    ----------
    units : iterable of str
        Unit names used by the model's Real variables.

    Returns
    -------
    xml.etree.ElementTree.Element
        ``<UnitDefinitions>`` with one ``<Unit>`` per distinct name (sorted).
        Units understood by :func:`base_unit_of` carry a ``<BaseUnit>``
        (``"1"`` gets an empty ``<BaseUnit/>``, i.e. dimensionless); other
        units are declared by name only.
    """
    root = Element("UnitDefinitions")
    for name in sorted(set(units)):
        unit_el = SubElement(root, "Unit", {"name": name})
        base = base_unit_of(name)
        if base is None:
            continue
        exponents, factor = base
        attrib = {d: str(exponents[d]) for d in BASE_UNIT_EXPONENTS if d in exponents}
        if factor != 1.0:
            attrib["factor"] = format_real(factor)
        SubElement(unit_el, "BaseUnit", attrib)
    return root
