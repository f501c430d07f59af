"""Explicit identities: when two parts of different runs may be shared or evaluated together.

The batched engine evaluates equal parts of its simulations once (the secondary costs of a group
of runs in one vectorised call, one reference sample per distinct trajectory, one stacked QP when
every run has the same limits and weights). Whether two parts are equal is decided by their
:meth:`Identified.identity`, never by ``repr`` or ``pickle`` (a ``repr`` may leave out what
matters, as a user cost's functions; ``pickle`` fails on closures and sees caches):

- a class that declares :attr:`Identified.identity_fields` *itself* has the identity
  ``(module, qualified name, frozen value of each field…)``: equal type and equal parameters;
- any other object, and so every subclass that does not declare its own fields (it may carry
  parameters its parent does not know), is identified by the object itself (``id``): it is shared
  only with itself, so it is never merged with a different one by mistake.

Values are frozen by :func:`freeze`: numbers, strings and ``None`` as themselves with their type,
arrays by dtype, shape and bytes, tuples and lists element by element, mappings as sets of pairs,
:class:`Identified` objects by their identity, and anything else (user callables above all) by
object identity. An object's
identity is meaningful while it is alive (``id`` is reused after it is collected); the engine
compares the identities of parts it holds.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping
from typing import Any, ClassVar

import numpy as np


def freeze(value: Any) -> Hashable:
    """A hashable key equal for two values exactly when they may be treated as the same (module docstring)."""
    if isinstance(value, Identified):
        return value.identity()
    if value is None or isinstance(value, (bool, int, float, complex, str, bytes)):
        return (type(value).__name__, value)
    if isinstance(value, np.ndarray):
        return ("ndarray", value.dtype.str, value.shape, np.ascontiguousarray(value).tobytes())
    if isinstance(value, np.generic):
        return ("ndarray", value.dtype.str, (), value.tobytes())
    if isinstance(value, (tuple, list)):
        return (type(value).__name__, *(freeze(v) for v in value))
    if isinstance(value, Mapping):
        return ("mapping", frozenset((freeze(k), freeze(v)) for k, v in value.items()))
    return ("object", id(value))


class Identified:
    """Something whose equality with another instance is declared, not guessed (module docstring).

    Attributes:
        identity_fields: The names of the attributes that define the instance, on the class
            that declares them (``None``, or not declared on the class itself: object identity).
    """

    identity_fields: ClassVar[tuple[str, ...] | None] = None

    def identity(self) -> Hashable:
        """``(module, qualified name, frozen fields…)``, or ``("object", id)`` (module docstring)."""
        cls = type(self)
        fields = cls.__dict__.get("identity_fields")
        if fields is None:
            return ("object", id(self))
        return (cls.__module__, cls.__qualname__, *(freeze(getattr(self, name)) for name in fields))
