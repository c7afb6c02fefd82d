"""Units of the project's parameter and signal strings as FMI 2.0 unit definitions.

A unit string as the parameter files and the DBC write it (``"m^3/(s*Pa)"``, ``"N*m"``,
``"rpm"``) becomes the exponents of the FMI base units (kg, m, s, A, K, mol, cd, rad) and a
factor, so that a tool that reads the FMU's ``<UnitDefinitions>`` can check a connection
(``value_base = factor * value``). Dimensionless ``"-"`` has no unit. A unit with a
fractional exponent (``"Pa/(m^3/s)^1.75"``) or a name not listed here is still declared, but
without a base unit.

>>> base_unit("m^3/(s*Pa)")
({'kg': -1, 'm': 4, 's': 1}, 1.0)
>>> base_unit("rpm")[1] == 2.0 * math.pi / 60.0
True
>>> base_unit("Pa/(m^3/s)^1.75") is None
True
"""

from __future__ import annotations

import math
import re
from xml.etree.ElementTree import Element, SubElement

__all__ = ["BASE", "base_unit", "unit_definitions"]

#: the FMI 2.0 base units, in the order of the BaseUnit element's attributes
BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")

_Dim = dict[str, float]

#: named units: (exponents of the base units, factor to them)
_NAMED: dict[str, tuple[_Dim, float]] = {
    "kg": ({"kg": 1}, 1.0), "m": ({"m": 1}, 1.0), "s": ({"s": 1}, 1.0),
    "A": ({"A": 1}, 1.0), "K": ({"K": 1}, 1.0), "rad": ({"rad": 1}, 1.0),
    "N": ({"kg": 1, "m": 1, "s": -2}, 1.0), "Pa": ({"kg": 1, "m": -1, "s": -2}, 1.0),
    "W": ({"kg": 1, "m": 2, "s": -3}, 1.0), "J": ({"kg": 1, "m": 2, "s": -2}, 1.0),
    "V": ({"kg": 1, "m": 2, "s": -3, "A": -1}, 1.0), "Hz": ({"s": -1}, 1.0),
    "rev": ({"rad": 1}, 2.0 * math.pi), "rpm": ({"rad": 1, "s": -1}, 2.0 * math.pi / 60.0),
    "bar": ({"kg": 1, "m": -1, "s": -2}, 1.0e5), "mm": ({"m": 1}, 1.0e-3),
}

_TOKEN = re.compile(r"\s*(?:([A-Za-z_]+)|(\d+(?:\.\d+)?)|(.))")


def _tokens(text: str) -> list[str]:
    out: list[str] = []
    for m in _TOKEN.finditer(text):
        tok = m.group(1) or m.group(2) or m.group(3)
        if tok and not tok.isspace():
            out.append(tok)
    return out


class _Parser:
    """Recursive descent over ``expr := term (('*' | '/') term)*``,
    ``term := factor ('^' number)?``, ``factor := name | number | '(' expr ')'``."""

    def __init__(self, text: str) -> None:
        self.toks = _tokens(text)
        self.i = 0

    def peek(self) -> str:
        return self.toks[self.i] if self.i < len(self.toks) else ""

    def take(self) -> str:
        tok = self.peek()
        self.i += 1
        return tok

    def expr(self) -> tuple[_Dim, float]:
        dim, fac = self.term()
        while self.peek() in ("*", "/"):
            op = self.take()
            d2, f2 = self.term()
            sign = 1.0 if op == "*" else -1.0
            for k, e in d2.items():
                dim[k] = dim.get(k, 0.0) + sign * e
            fac = fac * f2 if op == "*" else fac / f2
        return dim, fac

    def term(self) -> tuple[_Dim, float]:
        dim, fac = self.factor()
        if self.peek() == "^":
            self.take()
            p = float(self.take())
            dim = {k: e * p for k, e in dim.items()}
            fac = fac**p
        return dim, fac

    def factor(self) -> tuple[_Dim, float]:
        tok = self.take()
        if tok == "(":
            out = self.expr()
            if self.take() != ")":
                raise ValueError("expected ')'")
            return out
        if tok in _NAMED:
            dim, fac = _NAMED[tok]
            return dict(dim), fac
        if tok.replace(".", "", 1).isdigit():
            return {}, float(tok)
        raise ValueError(f"unknown unit {tok!r}")


def base_unit(unit: str) -> tuple[dict[str, int], float] | None:
    """(integer exponents of the base units, factor) of ``unit``; None if it has none."""
    try:
        p = _Parser(unit)
        dim, fac = p.expr()
        if p.i != len(p.toks):
            return None
    except (ValueError, IndexError):
        return None
    if any(e != int(e) for e in dim.values()):
        return None
    return {k: int(e) for k in BASE if (e := dim.get(k, 0.0)) != 0}, fac


def unit_definitions(units: dict[str, dict[str, float]]) -> Element:
    """``<UnitDefinitions>`` for ``{unit: {display unit: factor}}`` (display value =
    factor * value), each unit with its base unit where it has one."""
    root = Element("UnitDefinitions")
    for name in sorted(units):
        u = SubElement(root, "Unit", {"name": name})
        base = base_unit(name)
        if base is not None:
            exps, fac = base
            attrib = {k: str(v) for k, v in exps.items()}
            if fac != 1.0:
                attrib["factor"] = repr(fac)
            SubElement(u, "BaseUnit", attrib)
        for disp, fac in sorted(units[name].items()):
            SubElement(u, "DisplayUnit", {"name": disp, "factor": repr(fac)})
    return root
