"""Every method's colour: the same in every figure of a report and in every video of a run.

The built-in methods take the colours in the registry's order; any other method (a plugin) one
fixed by its name, after them.
"""

from __future__ import annotations

from redqp.resolvers.methods import METHODS

#: The colours, in the methods' order: black, then the Okabe–Ito colour-blind-safe set.
PALETTE = ("#000000", "#56B4E9", "#D55E00", "#009E73", "#CC79A7", "#0072B2", "#E69F00", "#F0E442")

_ORDER = tuple(METHODS)


def method_index(method: str) -> int:
    """The place of ``method``: its position among the built-in methods, or one fixed by its name after them."""
    return _ORDER.index(method) if method in _ORDER else len(_ORDER) + sum(map(ord, method))


def method_color(method: str) -> str:
    """A fixed colour per method, the same in every figure and video."""
    return PALETTE[method_index(method) % len(PALETTE)]


__all__ = ["PALETTE", "method_color", "method_index"]
