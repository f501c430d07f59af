"""Settings as nested mappings: dotted keys, merging, grid points and ``when`` conditions.

Pure functions on plain data (what YAML gives), used by :mod:`redqp.config.comparison`:

- :func:`nest` turns dotted keys into nested mappings (``outer.alpha: 1`` → ``outer: {alpha: 1}``);
- :func:`merge` lays one nested mapping over another, mappings merged key by key;
- :func:`leaves` and :func:`get` read key paths of a nested mapping;
- :func:`grid_points` is the product of a grid's values, :func:`run_label` the name part of one value;
- :func:`matches` tests an override's ``when`` against a run's settings.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable, Sequence
from typing import Any

Loc = tuple[str | int, ...]
#: One value of a grid key: ``(label, value, position in the file)``, position ``[i]`` or ``.<label>``.
GridValue = tuple[str, Any, str]


def nest(settings: dict[str, Any]) -> dict[str, Any]:
    """Expand dotted keys (``outer.alpha: 1`` → ``outer: {alpha: 1}``), recursively."""
    out: dict[str, Any] = {}
    for key, value in settings.items():
        parts = str(key).split(".")
        nested = nest(value) if isinstance(value, dict) else value
        for part in reversed(parts[1:]):
            nested = {part: nested}
        out = merge(out, {parts[0]: nested})
    return out


def merge(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """``b`` laid over ``a``: mappings in both are merged key by key, anything else of ``b`` wins."""
    out = dict(a)
    for key, value in b.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def leaves(nested: dict[str, Any], prefix: Loc = ()) -> list[Loc]:
    """The key paths of a nested mapping's values that are not non-empty mappings, in order."""
    out: list[Loc] = []
    for key, value in nested.items():
        path = (*prefix, key)
        if isinstance(value, dict) and value:
            out.extend(leaves(value, path))
        else:
            out.append(path)
    return out


def get(nested: dict[str, Any], parts: Iterable[str]) -> tuple[bool, Any]:
    """``(True, value)`` at a key path, ``(False, None)`` when it is not there."""
    node: Any = nested
    for part in parts:
        if not isinstance(node, dict) or part not in node:
            return False, None
        node = node[part]
    return True, node


def value_label(value: Any) -> str:
    """A value as a run-name part: ``-20.0`` → ``-20``, ``[a, b]`` → ``a,b``, ``[]`` → ``none``."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return format(value, "g")
    if isinstance(value, (list, tuple)):
        return ",".join(value_label(v) for v in value) or "none"
    if isinstance(value, dict):
        return "+".join(f"{k}={value_label(v)}" for k, v in value.items()) or "none"
    return "null" if value is None else str(value)


def grid_values(values: list[Any] | dict[str, Any]) -> list[GridValue]:
    """The values of one grid key: a list (labels from the values) or a mapping label → value."""
    if isinstance(values, dict):
        return [(str(k), v, f".{k}") for k, v in values.items()]
    return [(value_label(v), v, f"[{i}]") for i, v in enumerate(values)]


def grid_points(grid: Sequence[tuple[str, Sequence[GridValue]]]) -> list[tuple[tuple[str, GridValue], ...]]:
    """Every combination of a grid's values, first key slowest: ``((key, value), ...)`` each."""
    keys = [key for key, _ in grid]
    return [tuple(zip(keys, combo, strict=True)) for combo in itertools.product(*[values for _, values in grid])]


def run_label(key: str, label: str, keys: Sequence[str]) -> str:
    """The run-name part of one grid value: the label for ``outer.method``, else ``<leaf>=<label>``.

    The leaf is the last part of the key path, or the whole path when another swept key ends in
    the same leaf.
    """
    if key == "outer.method":
        return label
    leaf = key.rsplit(".", 1)[-1]
    same_leaf = [k for k in keys if k.rsplit(".", 1)[-1] == leaf]
    return f"{key if len(same_leaf) > 1 else leaf}={label}"


def matches(settings: dict[str, Any], when: dict[str, Any], default: Callable[[list[str]], Any]) -> bool:
    """Whether every ``when`` entry matches ``settings`` (nested).

    A ``when`` value that is a list matches any of its values; a key the settings do not set is
    compared through ``default(key path)``.
    """
    nested = nest(when)
    for leaf in leaves(nested):
        parts = [str(p) for p in leaf]
        expected = get(nested, parts)[1]
        found, value = get(settings, parts)
        if not found:
            value = default(parts)
        if isinstance(expected, list):
            if value not in expected:
                return False
        elif value != expected:
            return False
    return True


__all__ = [
    "GridValue",
    "Loc",
    "get",
    "grid_points",
    "grid_values",
    "leaves",
    "matches",
    "merge",
    "nest",
    "run_label",
    "value_label",
]
