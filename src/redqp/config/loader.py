"""Read run configurations from YAML and turn every problem into one line naming file and key.

A message has the form ``<file>: <key.path>: <what is wrong>; allowed: <what is allowed>``, for
example::

    bad.yaml: outer.method: 'foo' is not allowed; allowed: pseudoinverse, damped_pseudoinverse, ...
    bad.yaml: outer.alpah: unknown key 'alpah' (did you mean 'alpha'?); allowed keys: method, K, ...
    bad.yaml: line 3, column 7: YAML syntax error: mapping values are not allowed here

Key paths are dotted, with list positions in brackets (``outer.limits[0].type``). Checks happen in
three stages: the YAML itself (syntax, duplicate keys, top level a mapping; the first problem
stops), then the pydantic schema of :mod:`redqp.config.schema` (unknown keys, types, ranges:
every problem is reported, one line each), and when the schema holds the cross-field rules of
:mod:`redqp.config.rules` (files exist, durations fit, settings apply to the chosen method;
every broken rule, one line each).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ValidationError

from redqp.config.describe import Node, Schema, root_node, show, unknown_key
from redqp.config.rules import RULE_ERROR, broken
from redqp.config.schema import RunConfig
from redqp.errors import ConfigError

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
        raise ConfigError(f"{source}: {show(bad[0])}: key is not a string; allowed: key names")
    return data


def _kind(value: Any) -> str:
    if isinstance(value, dict):
        return "mapping"
    if isinstance(value, list):
        return "list"
    if isinstance(value, str):
        return "string"
    return type(value).__name__


# ---------------------------------------------------------------------------------------------
# Placing a pydantic error in the schema


@dataclass(frozen=True)
class _Walk:
    """Where a pydantic error location lands in the schema."""

    path: Loc  # the key path as a user writes it (no union member labels or tags)
    node: Node  # the JSON-schema node at that path
    parent: Node | None  # the node holding the last key (for unknown keys)
    union_path: Loc | None  # the path of the innermost undiscriminated union crossed, if any


def _walk(schema: Schema, loc: Loc) -> _Walk:
    node = root_node(schema.root)
    parent: Node | None = None
    path: list[str | int] = []
    union_path: Loc | None = None
    items = list(loc)
    for i, part in enumerate(items):
        node = schema.non_null(node)
        if schema.is_union(node) and schema.discriminator(node) is not None:
            member = schema.member_with_tag(node, str(part))
            if member is not None:  # pydantic puts the tag into the location
                node = member
                continue
        if schema.is_union(node) and isinstance(part, str) and part not in schema.fields(node):
            # pydantic names the member tried, e.g. 'constrained-float', 'list[constrained-float]'
            # or a model's name ('PluginConfig')
            union_path = tuple(path)
            nxt = items[i + 1] if i + 1 < len(items) else None
            if nxt is None:
                break
            members = [schema.non_null(m) for m in schema.members(node) if m.get("type") != "null"]
            named = [m for m in members if schema.is_model(m) and m.get("title") == part]
            wanted = named or [
                m
                for m in members
                if not schema.is_model(m) and (schema.container(m) is not None) == isinstance(nxt, int)
            ]
            node = wanted[0] if wanted else node
            continue
        path.append(part)
        fields = schema.fields(node)
        if fields:
            parent = node
            node = schema.node(fields[part]) if isinstance(part, str) and part in fields else {}
        elif schema.container(node) is not None:
            parent = node
            node = schema.item(node, part)
        else:
            node = {}
    return _Walk(tuple(path), node, parent, union_path)


_RANGE_ERRORS = ("greater_than", "greater_than_equal", "less_than", "less_than_equal", "finite_number")


def _problem(schema: Schema, error: Any) -> tuple[Problem, _Walk]:
    walk = _walk(schema, tuple(error["loc"]))
    describe = schema.describe
    kind = error["type"]
    value = error.get("input")
    ctx = error.get("ctx") or {}
    path = walk.path
    if kind == "extra_forbidden":
        allowed = list(schema.fields(walk.parent)) if walk.parent is not None else []
        return Problem(
            path, unknown_key(str(path[-1]) if path else "?", allowed), ", ".join(allowed), "allowed keys"
        ), walk
    if kind == "missing":
        return Problem(path, "required key is missing", describe(walk.node)), walk
    if kind == "union_tag_invalid":
        disc = schema.discriminator(walk.node) or "type"
        return Problem((*path, disc), f"{show(ctx.get('tag'))} is not allowed", ", ".join(schema.tags(walk.node))), walk
    if kind == "union_tag_not_found":
        disc = schema.discriminator(walk.node) or "type"
        return Problem((*path, disc), "required key is missing", ", ".join(schema.tags(walk.node))), walk
    if kind == RULE_ERROR:
        rule = _rule_problem(ctx)
        return Problem((*path, *rule.loc), rule.what, rule.allowed), walk
    if kind in ("value_error", "assertion_error"):
        exc = ctx.get("error")
        return Problem(path, str(exc) if exc is not None else error["msg"]), walk
    if kind in _RANGE_ERRORS[:-1]:
        return Problem(path, f"{show(value)} is out of range", describe(walk.node)), walk
    if kind == "finite_number":
        return Problem(path, f"{show(value)} is not finite", "a finite number"), walk
    if kind in ("too_short", "too_long"):
        expected = ctx.get("max_length") if kind == "too_long" else ctx.get("min_length")
        actual = ctx.get("actual_length")
        what = (
            f"{show(value)} has {actual} items, expected {'at most' if kind == 'too_long' else 'at least'} {expected}"
        )
        return Problem(path, what, describe(walk.node)), walk
    return Problem(path, f"{show(value)} is not allowed", describe(walk.node)), walk


def _union_problem(schema: Schema, errors: list[tuple[Any, _Walk]], union_path: Loc) -> list[Problem]:
    """The problems of the errors from the members of one undiscriminated union at ``union_path``.

    The errors that reach into a member (``outer.K[1]``) are reported, one per key path; else the
    first range error; else one problem saying the value matches none of the members.
    """
    deeper: dict[Loc, Any] = {}
    for error, walk in errors:
        if len(walk.path) > len(union_path):
            deeper.setdefault(walk.path, error)
    if deeper:
        return [_problem(schema, error)[0] for error in deeper.values()]
    ranged = [error for error, _ in errors if error["type"] in _RANGE_ERRORS]
    if ranged:
        return [_problem(schema, ranged[0])[0]]
    union = _walk(schema, union_path).node if union_path else errors[0][1].node
    return [Problem(union_path, f"{show(errors[0][0].get('input'))} is not allowed", schema.describe(union))]


def schema_problems(root: type[BaseModel], exc: ValidationError) -> list[Problem]:
    """Every problem of a pydantic error, in words, in the order pydantic found them.

    Errors from the members of an undiscriminated union (``K: 35`` or ``K: [35, 35]``) are merged
    per union (:func:`_union_problem`); a problem repeated word for word is given once.
    """
    schema = Schema(root)
    errors = [(error, _walk(schema, tuple(error["loc"]))) for error in exc.errors(include_url=False)]
    problems: list[Problem] = []
    unions: set[Loc] = set()
    for error, walk in errors:
        if walk.union_path is None:
            problems.append(_problem(schema, error)[0])
        elif walk.union_path not in unions:
            unions.add(walk.union_path)
            same = [(e, w) for e, w in errors if w.union_path == walk.union_path]
            problems.extend(_union_problem(schema, same, walk.union_path))
    return list(dict.fromkeys(problems))


def schema_problem(root: type[BaseModel], exc: ValidationError) -> Problem:
    """The first problem of :func:`schema_problems`."""
    return schema_problems(root, exc)[0]


def config_error(problems: Sequence[Problem], locate: Locator) -> ConfigError:
    """One :class:`ConfigError` holding every problem, one line each, placed by ``locate``."""
    return ConfigError("\n".join(problem.message(*locate(problem.loc)) for problem in problems))


def key_path_problem(parts: Sequence[str], root: type[BaseModel] = RunConfig) -> Problem | None:
    """Why a dotted key path does not name a setting of ``root`` (``None`` when it does).

    Any key below a free-form mapping (``robot.limits_deg``, ``outer.solver_settings``) is accepted.
    """
    schema = Schema(root)
    node = root_node(root)
    for i, part in enumerate(parts):
        fields = schema.fields(node)
        if fields:
            if part not in fields:
                where = f" in {'.'.join(parts[:i])}" if i else ""
                return Problem(tuple(parts), unknown_key(part, list(fields), where), ", ".join(fields), "allowed keys")
            node = schema.node(fields[part])
        elif schema.container(node) == "dict" or not schema.non_null(node):
            return None
        else:
            return Problem(tuple(parts), f"{'.'.join(parts[:i])} has no sub-keys", schema.describe(node))
    return None


# ---------------------------------------------------------------------------------------------
# Run configs


def resolve_paths(data: dict[str, Any], base_dir: Path) -> dict[str, Any]:
    """A copy of raw settings with relative file paths made absolute against ``base_dir``.

    The paths are ``robot.mjcf`` and each folder of ``robot.package_dirs``; a ``python:`` plugin of
    ``outer.method``, ``outer.cost`` or ``outer.solver`` (there also the string
    ``"module:attribute"``) imports from ``base_dir`` (its ``path``, resolved against it when given).
    Anything else (or a value of the wrong type, left for the schema to name) is kept as it is.
    """
    robot = data.get("robot")
    if isinstance(robot, dict):

        def absolute(value: Any) -> Any:
            if isinstance(value, str) and not Path(value).is_absolute():
                return str((base_dir / value).resolve())
            return value

        resolved = dict(robot)
        if "mjcf" in robot:
            resolved["mjcf"] = absolute(robot["mjcf"])
        if isinstance(robot.get("package_dirs"), list):
            resolved["package_dirs"] = [absolute(folder) for folder in robot["package_dirs"]]
        if resolved != robot:
            data = {**data, "robot": resolved}
    outer = data.get("outer")
    if isinstance(outer, dict):
        plugins = {key: _plugin_at(outer[key], base_dir) for key in ("method", "cost", "solver") if key in outer}
        if any(plugins[key] is not outer[key] for key in plugins):
            data = {**data, "outer": {**outer, **plugins}}
    return data


def _rule_problem(ctx: dict[str, Any]) -> Problem:
    """The problem of a broken rule, from its error's context (see :mod:`redqp.config.rules`)."""
    return Problem(tuple(ctx["path"]), ctx["what"], ctx["allowed"])


def _plugin_at(value: Any, base_dir: Path) -> Any:
    """``value`` with its plugin's ``path`` made absolute (``"module:attribute"`` as a plugin mapping)."""
    if isinstance(value, str) and ":" in value:
        value = {"python": value}
    if not isinstance(value, dict) or "python" not in value:
        return value
    path = value.get("path")
    if path is None:
        return {**value, "path": str(base_dir.resolve())}
    if isinstance(path, str) and not Path(path).is_absolute():
        return {**value, "path": str((base_dir / path).resolve())}
    return value


def validate_run(data: dict[str, Any], locate: Locator) -> RunConfig:
    """Validate raw settings into a :class:`RunConfig`, or raise a one-line :class:`ConfigError`.

    Args:
        data: The settings (relative paths already resolved, see :func:`resolve_paths`).
        locate: Maps a problem's key path to the file and key path to name in the message.

    Every problem is reported, one line each: all those of the schema, or, when the schema
    holds, every broken cross-field rule of :mod:`redqp.config.rules`.
    """
    try:
        config = RunConfig.model_validate(data)
    except ValidationError as exc:
        raise config_error(schema_problems(RunConfig, exc), locate) from None
    problems = [_rule_problem(error.context or {}) for error in broken(config)]
    if problems:
        raise config_error(problems, locate)
    return config


def load_run_config(path: str | Path) -> RunConfig:
    """Read and validate one run configuration file (relative MJCF paths: to the file)."""
    path = Path(path)
    data = resolve_paths(read_yaml(path), path.parent)
    return validate_run(data, lambda loc: (str(path), dotted(loc)))


__all__ = [
    "Problem",
    "config_error",
    "dotted",
    "key_path_problem",
    "load_run_config",
    "read_yaml",
    "resolve_paths",
    "schema_problem",
    "schema_problems",
    "validate_run",
]
