"""Read run configurations from YAML and turn every problem into one line naming file and key.

A message has the form ``<file>: <key.path>: <what is wrong>; allowed: <what is allowed>``, for
example::

    bad.yaml: outer.method: 'foo' is not allowed; allowed: pseudoinverse, damped_pseudoinverse, ...
    bad.yaml: outer.alpah: unknown key 'alpah' (did you mean 'alpha'?); allowed keys: method, K, ...
    bad.yaml: line 3, column 7: YAML syntax error: mapping values are not allowed here

Key paths are dotted, with list positions in brackets (``outer.limits[0].type``). Checks happen in
two stages, each stopping at its first problem: the YAML itself (syntax, duplicate keys, top
level a mapping), then the pydantic schema of :mod:`redqp.config.schema` (unknown keys, types,
ranges, and last the cross-field rules of :mod:`redqp.config.rules`: files exist, durations fit,
settings apply to the chosen method).
"""

from __future__ import annotations

import difflib
import math
import types
import typing
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Union

import annotated_types
import yaml
from pydantic import BaseModel, ValidationError
from pydantic.fields import FieldInfo

from redqp.config.rules import RULE_ERROR, RULES_CONTEXT
from redqp.config.schema import RunConfig
from redqp.errors import ConfigError
from redqp.registry import installed_solvers

Loc = tuple[str | int, ...]
#: Maps the key path of a problem to ``(file, key path as written there)``.
Locator = Callable[[Loc], tuple[str, str]]


def dotted(loc: Sequence[str | int]) -> str:
    r"""``("outer", "limits", 0, "type")`` → ``"outer.limits[0].type"``.

    A key with a line break or another unprintable character is quoted (``outer['a\nb']``), so
    a message stays one line.
    """
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif not str(part).isprintable():
            out += f"[{str(part)!r}]"
        else:
            out += f".{part}" if out else str(part)
    return out


@dataclass(frozen=True)
class Problem:
    """One thing wrong in a config, before it is placed in a file."""

    loc: Loc
    what: str
    allowed: str | None = None
    allowed_label: str = "allowed"

    def message(self, source: str, label: str) -> str:
        """The one-line message, ``label`` being the key path as written in ``source``."""
        text = f"{source}: {label}: {self.what}" if label else f"{source}: {self.what}"
        return f"{text}; {self.allowed_label}: {self.allowed}" if self.allowed else text


# ---------------------------------------------------------------------------------------------
# YAML


class _UniqueKeyLoader(yaml.SafeLoader):
    """A safe loader that refuses a key repeated in one mapping (PyYAML keeps the last silently)."""


def _construct_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
    seen: set[Any] = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}; each key may appear once", key_node.start_mark
            )
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def read_yaml(path: Path) -> dict[str, Any]:
    """Parse a YAML file whose top level is a mapping.

    Raises:
        ConfigError: The file is missing or unreadable, is not valid YAML (the message gives line
            and column), repeats a key, is empty, or is not a mapping.
    """
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{source}: file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{source}: cannot be read: {exc}") from None
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader subclass
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        problem = exc.problem or exc.context or "invalid YAML"
        kind = "" if "duplicate key" in problem else "YAML syntax error: "
        raise ConfigError(f"{source}: {where}{kind}{problem}") from None
    except yaml.reader.ReaderError as exc:  # a character YAML does not allow (NUL, other controls)
        what = str(exc).splitlines()[0]
        raise ConfigError(f"{source}: character {exc.position + 1}: YAML syntax error: {what}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{source}: YAML syntax error: {' '.join(str(exc).split())}") from None
    if data is None:
        raise ConfigError(f"{source}: the file is empty; allowed: a run config or a comparison (a mapping of keys)")
    if not isinstance(data, dict):
        raise ConfigError(
            f"{source}: the top level is a {_kind(data)}; allowed: a run config or a comparison (a mapping of keys)"
        )
    bad = [k for k in data if not isinstance(k, str)]
    if bad:
        raise ConfigError(f"{source}: {_show(bad[0])}: key is not a string; allowed: key names")
    return data


def _kind(value: Any) -> str:
    if isinstance(value, dict):
        return "mapping"
    if isinstance(value, list):
        return "list"
    if isinstance(value, str):
        return "string"
    return type(value).__name__


def _show(value: Any, limit: int = 40) -> str:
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
        text = "[" + ", ".join(_show(v, limit) for v in value) + "]"
    elif isinstance(value, dict):
        text = "{" + ", ".join(f"{_key(k)}: {_show(v, limit)}" for k, v in value.items()) + "}"
    else:
        text = str(value) if str(value).isprintable() else repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _key(key: Any) -> str:
    """A mapping key for messages: as written, quoted when it holds a line break or control character."""
    return key if isinstance(key, str) and key.isprintable() else repr(key)


# ---------------------------------------------------------------------------------------------
# Describing the schema: what a key path is, and what it allows


@dataclass(frozen=True)
class _Node:
    """A type in the schema with the constraints attached to it."""

    tp: Any
    metadata: tuple[Any, ...] = ()
    discriminator: str | None = None

    @classmethod
    def of_field(cls, field: FieldInfo) -> _Node:
        return cls(
            field.annotation,
            tuple(field.metadata),
            field.discriminator if isinstance(field.discriminator, str) else None,
        ).strip()

    def strip(self) -> _Node:
        """Unwrap ``Annotated[...]``, moving its metadata and discriminator onto the node."""
        tp, meta, disc = self.tp, list(self.metadata), self.discriminator
        while typing.get_origin(tp) is typing.Annotated:
            args = typing.get_args(tp)
            tp = args[0]
            for extra in args[1:]:
                if isinstance(extra, FieldInfo):
                    meta.extend(extra.metadata)
                    if isinstance(extra.discriminator, str):
                        disc = extra.discriminator
                else:
                    meta.append(extra)
        return _Node(tp, tuple(meta), disc)

    @property
    def origin(self) -> Any:
        return typing.get_origin(self.tp)

    @property
    def args(self) -> tuple[Any, ...]:
        return typing.get_args(self.tp)

    def is_union(self) -> bool:
        return self.origin in (Union, types.UnionType)

    def is_model(self) -> bool:
        return isinstance(self.tp, type) and issubclass(self.tp, BaseModel)

    def members(self) -> list[_Node]:
        return [_Node(a).strip() for a in self.args]

    def non_null(self) -> _Node:
        """``X | None`` → ``X``; unions of several non-null members stay unions."""
        if not self.is_union():
            return self
        members = [m for m in self.members() if m.tp is not type(None)]
        if len(members) == 1 and self.discriminator is None:
            only = members[0]
            return _Node(only.tp, only.metadata + self.metadata, only.discriminator)
        return self

    def models(self) -> list[type[BaseModel]]:
        """The models this node can be (one for a model, several for a union of models)."""
        node = self.non_null()
        if node.is_model():
            return [node.tp]
        if node.is_union():
            return [m.tp for m in node.members() if m.is_model()]
        return []

    def tags(self) -> list[str]:
        """The discriminator values of a tagged union."""
        out: list[str] = []
        for model in self.non_null().models():
            node = _Node.of_field(model.model_fields[self.discriminator or "type"])
            out.extend(str(v) for v in node.args)
        return out

    def member_with_tag(self, tag: str) -> _Node | None:
        for model in self.non_null().models():
            field = model.model_fields.get(self.discriminator or "type")
            if field is not None and tag in typing.get_args(field.annotation):
                return _Node(model)
        return None

    def container(self) -> Literal["list", "tuple", "dict"] | None:
        node = self.non_null()
        if node.origin is list:
            return "list"
        if node.origin is tuple:
            return "tuple"
        if node.origin is dict:
            return "dict"
        return None

    def item(self, index: int | str) -> _Node:
        """The node of an element of a list, tuple or dict."""
        node = self.non_null()
        args = node.args
        if node.origin is dict:
            return _Node(args[1]).strip()
        if node.origin is tuple and args and not (len(args) == 2 and args[1] is Ellipsis):
            return _Node(args[min(int(index), len(args) - 1)]).strip()
        return _Node(args[0] if args else Any).strip()


def _bounds(metadata: Sequence[Any]) -> str:
    parts = []
    for m in metadata:
        for attr, sign in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
            value = getattr(m, attr, None) if isinstance(m, annotated_types.BaseMetadata) else None
            if value is not None:
                parts.append(f"{sign} {value:g}" if isinstance(value, (int, float)) else f"{sign} {value}")
    return " and ".join(parts)


def describe(node: _Node, plural: bool = False) -> str:
    """Words for what a schema node accepts, e.g. ``a number > 0 or a list of numbers > 0``."""
    node = node.strip()
    tp = node.tp
    bounds = _bounds(node.metadata)
    suffix = f" {bounds}" if bounds else ""
    if node.is_union():
        if node.discriminator is not None:
            text = f"a mapping with {node.discriminator}: {', '.join(node.tags())}"
            return f"mappings with {node.discriminator}: {', '.join(node.tags())}" if plural else text
        members = node.members()
        words = [describe(m, plural) for m in members if m.tp is not type(None)]
        if any(m.tp is type(None) for m in members):
            words.append("null")
        return " or ".join(words)
    if node.origin is Literal:
        return ", ".join(str(v) for v in node.args)
    if tp is type(None):
        return "null"
    if tp is Any:
        return "any values" if plural else "any value"
    if tp is bool:
        return "booleans" if plural else "true or false"
    if tp is float:
        return ("numbers" if plural else "a number") + suffix
    if tp is int:
        return ("integers" if plural else "an integer") + suffix
    if tp is str:
        return "strings" if plural else "a string"
    if isinstance(tp, type) and issubclass(tp, Path):
        return "file paths" if plural else "a file path"
    if node.is_model():
        keys = ", ".join(tp.model_fields)
        return f"mappings with keys {keys}" if plural else f"a mapping with keys {keys}"
    kind = node.container()
    if kind == "list":
        return ("lists of " if plural else "a list of ") + describe(node.item(0), plural=True)
    if kind == "tuple":
        count = len(node.args)
        return ("lists of " if plural else "a list of ") + f"{count} " + describe(node.item(0), plural=True)
    if kind == "dict":
        return ("mappings" if plural else "a mapping") + " of names to " + describe(node.item(""), plural=True)
    return getattr(tp, "__name__", str(tp))


@dataclass(frozen=True)
class _Walk:
    """Where a pydantic error location lands in the schema."""

    path: Loc  # the key path as a user writes it (no union member labels or tags)
    node: _Node  # the schema node at that path
    parent: _Node | None  # the node holding the last key (for unknown keys)
    union_path: Loc | None  # the path of the innermost undiscriminated union crossed, if any


def _walk(root: type[BaseModel], loc: Loc) -> _Walk:
    node = _Node(root)
    parent: _Node | None = None
    path: list[str | int] = []
    union_path: Loc | None = None
    items = list(loc)
    for i, part in enumerate(items):
        node = node.strip().non_null()
        if node.is_union() and node.discriminator is not None:
            member = node.member_with_tag(str(part))
            if member is not None:  # pydantic puts the tag into the location
                node = member
                continue
        if node.is_union() and not node.models() and isinstance(part, str):
            # pydantic names the member tried, e.g. 'constrained-float' or 'list[constrained-float]'
            union_path = tuple(path)
            nxt = items[i + 1] if i + 1 < len(items) else None
            if nxt is None:
                break
            members = [m.non_null() for m in node.members() if m.tp is not type(None)]
            wanted = [m for m in members if (m.container() is not None) == isinstance(nxt, int)]
            node = wanted[0] if wanted else node
            continue
        path.append(part)
        models = node.models()
        if models:
            parent = node
            fields = {name: f for model in models for name, f in model.model_fields.items()}
            node = _Node.of_field(fields[part]) if isinstance(part, str) and part in fields else _Node(Any)
        elif node.container() is not None:
            parent = node
            node = node.item(part)
        else:
            node = _Node(Any)
    return _Walk(tuple(path), node, parent, union_path)


def _allowed_keys(parent: _Node | None) -> list[str]:
    if parent is None:
        return []
    return [name for model in parent.models() for name in model.model_fields]


_RANGE_ERRORS = ("greater_than", "greater_than_equal", "less_than", "less_than_equal", "finite_number")


def _problem(root: type[BaseModel], error: Any) -> tuple[Problem, _Walk]:
    walk = _walk(root, tuple(error["loc"]))
    kind = error["type"]
    value = error.get("input")
    ctx = error.get("ctx") or {}
    path = walk.path
    if kind == "extra_forbidden":
        key = str(path[-1]) if path else "?"
        allowed = _allowed_keys(walk.parent)
        guess = difflib.get_close_matches(key, allowed, n=1)
        hint = f" (did you mean {guess[0]!r}?)" if guess else ""
        return Problem(path, f"unknown key {key!r}{hint}", ", ".join(allowed), "allowed keys"), walk
    if kind == "missing":
        return Problem(path, "required key is missing", describe(walk.node)), walk
    if kind == "union_tag_invalid":
        disc = walk.node.discriminator or "type"
        return Problem((*path, disc), f"{_show(ctx.get('tag'))} is not allowed", ", ".join(walk.node.tags())), walk
    if kind == "union_tag_not_found":
        disc = walk.node.discriminator or "type"
        return Problem((*path, disc), "required key is missing", ", ".join(walk.node.tags())), walk
    if kind == RULE_ERROR:
        return Problem((*path, *ctx["path"]), ctx["what"], ctx["allowed"]), walk
    if kind in ("value_error", "assertion_error"):
        exc = ctx.get("error")
        return Problem(path, str(exc) if exc is not None else error["msg"]), walk
    if kind in _RANGE_ERRORS[:-1]:
        return Problem(path, f"{_show(value)} is out of range", describe(walk.node)), walk
    if kind == "finite_number":
        return Problem(path, f"{_show(value)} is not finite", "a finite number"), walk
    if kind in ("too_short", "too_long"):
        expected = ctx.get("max_length") if kind == "too_long" else ctx.get("min_length")
        actual = ctx.get("actual_length")
        what = (
            f"{_show(value)} has {actual} items, expected {'at most' if kind == 'too_long' else 'at least'} {expected}"
        )
        return Problem(path, what, describe(walk.node)), walk
    return Problem(path, f"{_show(value)} is not allowed", describe(walk.node)), walk


def schema_problem(root: type[BaseModel], exc: ValidationError) -> Problem:
    """The first problem of a pydantic error, in words.

    Errors from the members of an undiscriminated union (``K: 35`` or ``K: [35, 35]``) are merged:
    the deepest one is reported when it reaches into a member (``outer.K[1]``), otherwise one
    problem says the value matches none of the members.
    """
    errors = exc.errors(include_url=False)
    first, walk = _problem(root, errors[0])
    if walk.union_path is None:
        return first
    same = [e for e in errors if _walk(root, tuple(e["loc"])).union_path == walk.union_path]
    deeper = [e for e in same if len(_walk(root, tuple(e["loc"])).path) > len(walk.union_path)]
    if deeper:
        return _problem(root, deeper[0])[0]
    ranged = [e for e in same if e["type"] in _RANGE_ERRORS]
    if ranged:
        return _problem(root, ranged[0])[0]
    union = _walk(root, walk.union_path).node if walk.union_path else walk.node
    return Problem(walk.union_path, f"{_show(errors[0].get('input'))} is not allowed", describe(union))


def key_path_problem(parts: Sequence[str], root: type[BaseModel] = RunConfig) -> Problem | None:
    """Why a dotted key path does not name a setting of ``root`` (``None`` when it does).

    Any key below a free-form mapping (``robot.limits_deg``, ``outer.solver_settings``) is accepted.
    """
    node = _Node(root)
    for i, part in enumerate(parts):
        node = node.strip()
        models = node.models()
        if models:
            fields = {name: f for model in models for name, f in model.model_fields.items()}
            if part not in fields:
                allowed = list(fields)
                guess = difflib.get_close_matches(part, allowed, n=1)
                hint = f" (did you mean {guess[0]!r}?)" if guess else ""
                where = f" in {'.'.join(parts[:i])}" if i else ""
                return Problem(tuple(parts), f"unknown key {part!r}{where}{hint}", ", ".join(allowed), "allowed keys")
            node = _Node.of_field(fields[part])
        elif node.container() == "dict" or node.non_null().tp is Any:
            return None
        else:
            return Problem(tuple(parts), f"{'.'.join(parts[:i])} has no sub-keys", describe(node))
    return None


def field_default(parts: Sequence[str], root: type[BaseModel] = RunConfig) -> Any:
    """The schema default at a dotted key path (``None`` when there is none)."""
    node = _Node(root)
    default: Any = None
    for part in parts:
        models = node.strip().models()
        field = next((m.model_fields[part] for m in models if part in m.model_fields), None)
        if field is None:
            return None
        default = field.get_default(call_default_factory=True)
        node = _Node.of_field(field)
    if isinstance(default, BaseModel):
        return default.model_dump(mode="json")
    return default


# ---------------------------------------------------------------------------------------------
# Run configs


def resolve_paths(data: dict[str, Any], base_dir: Path) -> dict[str, Any]:
    """A copy of raw settings with a relative ``robot.mjcf`` made absolute against ``base_dir``."""
    robot = data.get("robot")
    if isinstance(robot, dict) and isinstance(robot.get("mjcf"), str) and not Path(robot["mjcf"]).is_absolute():
        robot = {**robot, "mjcf": str((base_dir / robot["mjcf"]).resolve())}
        return {**data, "robot": robot}
    return data


def validate_run(data: dict[str, Any], locate: Locator) -> RunConfig:
    """Validate raw settings into a :class:`RunConfig`, or raise a one-line :class:`ConfigError`.

    Args:
        data: The settings (relative paths already resolved, see :func:`resolve_paths`).
        locate: Maps a problem's key path to the file and key path to name in the message.
    """
    try:
        return RunConfig.model_validate(data, context=RULES_CONTEXT)
    except ValidationError as exc:
        problem = schema_problem(RunConfig, exc)
        raise ConfigError(problem.message(*locate(problem.loc))) from None


def load_run_config(path: str | Path) -> RunConfig:
    """Read and validate one run configuration file (relative MJCF paths: to the file)."""
    path = Path(path)
    data = resolve_paths(read_yaml(path), path.parent)
    return validate_run(data, lambda loc: (str(path), dotted(loc)))


# ---------------------------------------------------------------------------------------------
# The defaults table (README, `redqp list --defaults`)


def _default_text(field: FieldInfo) -> str:
    if field.is_required():
        return "required"
    value = field.get_default(call_default_factory=True)
    if isinstance(value, BaseModel):
        return ""
    if isinstance(value, Path):
        return str(value)
    return _show(value, limit=200)


def schema_rows(root: type[BaseModel] = RunConfig, prefix: str = "") -> list[tuple[str, str, str, str]]:
    """``(key path, allowed values, default, description)`` for every setting of ``root``.

    Nested mappings are expanded (``plant.friction.viscous``); the members of a tagged union are
    listed under their tag (``trajectory.radius (circle)``); list items as ``outer.limits[].type``.
    """
    rows: list[tuple[str, str, str, str]] = []
    for name, field in root.model_fields.items():
        key = f"{prefix}{name}"
        node = _Node.of_field(field).non_null()
        description = field.description or ""
        if node.is_model():
            rows.extend(schema_rows(node.tp, f"{key}."))
        elif node.is_union() and node.discriminator is not None:
            rows.append((key, describe(node), _default_text(field), description))
            for model in node.models():
                tag = typing.get_args(model.model_fields[node.discriminator].annotation)[0]
                sub = [r for r in schema_rows(model, f"{key}.") if r[0] != f"{key}.{node.discriminator}"]
                rows.extend((f"{k} ({tag})", a, d, t) for k, a, d, t in sub)
        elif node.container() == "list" and node.item(0).is_model():
            rows.append((key, describe(node), _default_text(field), description))
            rows.extend(schema_rows(node.item(0).tp, f"{key}[]."))
        else:
            rows.append((key, describe(_Node.of_field(field)), _default_text(field), description))
    return rows


def schema_markdown(root: type[BaseModel] = RunConfig) -> str:
    """:func:`schema_rows` as a Markdown table."""
    lines = ["| key | allowed | default | meaning |", "|---|---|---|---|"]
    for key, allowed, default, description in schema_rows(root):
        cells = (f"`{key}`", allowed, f"`{default}`" if default and default != "required" else default, description)
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines) + "\n"


__all__ = [
    "Problem",
    "describe",
    "dotted",
    "field_default",
    "installed_solvers",
    "key_path_problem",
    "load_run_config",
    "read_yaml",
    "resolve_paths",
    "schema_markdown",
    "schema_problem",
    "schema_rows",
    "validate_run",
]
