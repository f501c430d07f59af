"""A config schema in words, read from the models' JSON schema (``model_json_schema()``).

What a key path is, what it allows (``a number > 0 or a list of numbers > 0``), its default and
its description: for the loader's messages, the comparison's key checks and the defaults table of
``redqp list --defaults``. A node is a JSON-schema mapping with its ``$ref`` followed.
"""

from __future__ import annotations

import difflib
import functools
import math
from collections.abc import Mapping, Sequence
from typing import Any, Literal

from pydantic import BaseModel

from redqp.config.schema import RunConfig

Node = Mapping[str, Any]
_ANY: Node = {}
_NULL = {"type": "null"}


@functools.cache
def _schema(root: type[BaseModel]) -> dict[str, Any]:
    return root.model_json_schema()


def root_node(root: type[BaseModel]) -> Node:
    """The JSON schema of ``root``."""
    return _schema(root)


def resolve(root: type[BaseModel], node: Node) -> Node:
    """``node`` with its ``$ref`` followed (into ``root``'s ``$defs``)."""
    ref = node.get("$ref")
    return _schema(root)["$defs"][ref.rsplit("/", 1)[-1]] if isinstance(ref, str) else node


class Schema:
    """The JSON schema of one model, walked node by node."""

    def __init__(self, root: type[BaseModel]) -> None:
        self.root = root

    def node(self, node: Node) -> Node:
        return resolve(self.root, node)

    def members(self, node: Node) -> list[Node]:
        return [self.node(m) for m in node.get("anyOf", node.get("oneOf", []))]

    @staticmethod
    def is_union(node: Node) -> bool:
        return "anyOf" in node or "oneOf" in node

    @staticmethod
    def is_model(node: Node) -> bool:
        return node.get("type") == "object" and "properties" in node

    @staticmethod
    def discriminator(node: Node) -> str | None:
        disc = node.get("discriminator")
        return disc.get("propertyName") if isinstance(disc, Mapping) else None

    def non_null(self, node: Node) -> Node:
        """``X | None`` → ``X``; unions of several non-null members stay unions."""
        if not self.is_union(node):
            return node
        members = [m for m in self.members(node) if m != _NULL]
        if len(members) == 1 and self.discriminator(node) is None:
            return members[0]
        return node

    def models(self, node: Node) -> list[Node]:
        """The models this node can be (one for a model, several for a union of models)."""
        node = self.non_null(node)
        if self.is_model(node):
            return [node]
        if self.is_union(node):
            return [m for m in self.members(node) if self.is_model(m)]
        return []

    def fields(self, node: Node) -> dict[str, Node]:
        """The properties of the models this node can be, as written (``$ref`` not followed)."""
        return {name: prop for model in self.models(node) for name, prop in model["properties"].items()}

    def tags(self, node: Node) -> list[str]:
        """The discriminator values of a tagged union."""
        disc = self.discriminator(self.non_null(node)) or "type"
        return [str(v) for model in self.models(node) for v in _literals(model["properties"][disc])]

    def member_with_tag(self, node: Node, tag: str) -> Node | None:
        disc = self.discriminator(self.non_null(node)) or "type"
        for model in self.models(node):
            prop = model["properties"].get(disc)
            if prop is not None and tag in _literals(prop):
                return model
        return None

    def container(self, node: Node) -> Literal["list", "tuple", "dict"] | None:
        node = self.non_null(node)
        if node.get("type") == "array":
            return "tuple" if "prefixItems" in node else "list"
        if node.get("type") == "object" and "properties" not in node:
            return "dict"
        return None

    def item(self, node: Node, index: int | str) -> Node:
        """The node of an element of a list, tuple or dict."""
        node = self.non_null(node)
        if node.get("type") == "object":
            extra = node.get("additionalProperties", True)
            return self.node(extra) if isinstance(extra, Mapping) else _ANY
        prefix = node.get("prefixItems")
        if prefix:
            return self.node(prefix[min(int(index), len(prefix) - 1)])
        return self.node(node.get("items", _ANY))

    def describe(self, node: Node, plural: bool = False) -> str:
        """Words for what a node accepts, e.g. ``a number > 0 or a list of numbers > 0``."""
        node = self.node(node)
        kind = node.get("type")
        bounds = _bounds(node)
        suffix = f" {bounds}" if bounds else ""
        if self.is_union(node):
            disc = self.discriminator(node)
            if disc is not None:
                return f"{'mappings' if plural else 'a mapping'} with {disc}: {', '.join(self.tags(node))}"
            members = self.members(node)
            words = [self.describe(m, plural) for m in members if m != _NULL]
            return " or ".join(words + (["null"] if _NULL in members else []))
        if "enum" in node or "const" in node:
            return ", ".join(str(v) for v in _literals(node))
        if kind == "null":
            return "null"
        if not node:
            return "any values" if plural else "any value"
        if kind == "boolean":
            return "booleans" if plural else "true or false"
        if kind in ("number", "integer"):
            word = {"number": ("a number", "numbers"), "integer": ("an integer", "integers")}[kind][plural]
            return word + suffix
        if kind == "string":
            if node.get("format") == "path":
                return "file paths" if plural else "a file path"
            return "strings" if plural else "a string"
        if self.is_model(node):
            return f"{'mappings' if plural else 'a mapping'} with keys {', '.join(node['properties'])}"
        container = self.container(node)
        a_list = "lists of " if plural else "a list of "
        if container == "list":
            return a_list + self.describe(self.item(node, 0), plural=True)
        if container == "tuple":
            return a_list + f"{len(node['prefixItems'])} " + self.describe(self.item(node, 0), plural=True)
        if container == "dict":
            return ("mappings" if plural else "a mapping") + " of names to " + self.describe(self.item(node, ""), True)
        return str(kind)


def _literals(node: Node) -> list[Any]:
    return list(node["enum"]) if "enum" in node else [node["const"]] if "const" in node else []


def _bounds(node: Node) -> str:
    parts = []
    for key, sign in (("exclusiveMinimum", ">"), ("minimum", ">="), ("exclusiveMaximum", "<"), ("maximum", "<=")):
        value = node.get(key)
        if value is not None:
            parts.append(f"{sign} {value:g}" if isinstance(value, (int, float)) else f"{sign} {value}")
    return " and ".join(parts)


def show(value: Any, limit: int = 40) -> str:
    """A short, YAML-like rendering of an input value for messages."""
    if isinstance(value, str):
        text = repr(value)
    elif isinstance(value, bool):
        text = "true" if value else "false"
    elif value is None:
        text = "null"
    elif isinstance(value, float) and not math.isfinite(value):
        text = {math.inf: ".inf", -math.inf: "-.inf"}.get(value, ".nan")
    elif isinstance(value, (list, tuple)):
        text = "[" + ", ".join(show(v, limit) for v in value) + "]"
    elif isinstance(value, dict):
        text = "{" + ", ".join(f"{show_key(k)}: {show(v, limit)}" for k, v in value.items()) + "}"
    else:
        text = str(value) if str(value).isprintable() else repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def show_key(key: Any) -> str:
    """A mapping key for messages: as written, quoted when it holds a line break or control character."""
    return key if isinstance(key, str) and key.isprintable() else repr(key)


def unknown_key(key: str, allowed: Sequence[str], where: str = "") -> str:
    """``unknown key 'alpah' (did you mean 'alpha'?)``, the guess by :func:`difflib.get_close_matches`."""
    guess = difflib.get_close_matches(key, allowed, n=1)
    return f"unknown key {key!r}{where}" + (f" (did you mean {guess[0]!r}?)" if guess else "")


def field_default(parts: Sequence[str], root: type[BaseModel] = RunConfig) -> Any:
    """The schema default at a dotted key path, as JSON data (``None`` when there is none)."""
    schema = Schema(root)
    node = root_node(root)
    default: Any = None
    for part in parts:
        prop = schema.fields(node).get(part)
        if prop is None:
            return None
        default = prop.get("default")
        node = schema.node(prop)
    return default


# ---------------------------------------------------------------------------------------------
# The defaults table (README, `redqp list --defaults`)


def _default_text(schema: Schema, model: Node, name: str) -> str:
    prop = model["properties"][name]
    if name in model.get("required", ()):
        return "required"
    if "default" not in prop:  # a default_factory: the schema does not show it
        return ""
    value = prop["default"]
    return "" if schema.is_model(schema.non_null(schema.node(prop))) and isinstance(value, dict) else show(value, 200)


def _rows(schema: Schema, model: Node, prefix: str) -> list[tuple[str, str, str, str]]:
    rows: list[tuple[str, str, str, str]] = []
    for name, prop in model["properties"].items():
        key = f"{prefix}{name}"
        node = schema.non_null(schema.node(prop))
        row = (key, schema.describe(node), _default_text(schema, model, name), prop.get("description", ""))
        disc = schema.discriminator(node)
        if schema.is_model(node):
            rows.extend(_rows(schema, node, f"{key}."))
        elif schema.is_union(node) and disc is not None:
            rows.append(row)
            for member in schema.models(node):
                tag = _literals(member["properties"][disc])[0]
                sub = [r for r in _rows(schema, member, f"{key}.") if r[0] != f"{key}.{disc}"]
                rows.extend((f"{k} ({tag})", a, d, t) for k, a, d, t in sub)
        elif schema.container(node) == "list" and schema.is_model(schema.item(node, 0)):
            rows.append(row)
            rows.extend(_rows(schema, schema.item(node, 0), f"{key}[]."))
        else:
            rows.append((key, schema.describe(prop), *row[2:]))
    return rows


def schema_rows(root: type[BaseModel] = RunConfig) -> list[tuple[str, str, str, str]]:
    """``(key path, allowed values, default, description)`` for every setting of ``root``.

    Nested mappings are expanded (``plant.friction.viscous``); the members of a tagged union are
    listed under their tag (``trajectory.radius (circle)``); list items as ``outer.limits[].type``.
    """
    return _rows(Schema(root), root_node(root), "")


def schema_markdown(root: type[BaseModel] = RunConfig) -> str:
    """:func:`schema_rows` as a Markdown table."""
    lines = ["| key | allowed | default | meaning |", "|---|---|---|---|"]
    for key, allowed, default, description in schema_rows(root):
        cells = (f"`{key}`", allowed, f"`{default}`" if default and default != "required" else default, description)
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines) + "\n"


__all__ = [
    "Node",
    "Schema",
    "field_default",
    "resolve",
    "root_node",
    "schema_markdown",
    "schema_rows",
    "show",
    "show_key",
    "unknown_key",
]
