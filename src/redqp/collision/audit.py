r"""The plant as the judge: signed distances and contacts checked at every integration step.

A :class:`CollisionAudit` is called by the plant after each ``mj_step``; at that point the
plant's ``MjData`` holds the kinematics and the contacts of the state the step started from, at
``t = data.time − Δt``. Per check it

- evaluates the signed distance of every monitored pair (``mj_geomDistance``, capped at
  :data:`AUDIT_CUTOFF`) and keeps the smallest one seen, with its pair and time, and the smallest
  of the current control period (:attr:`CollisionAudit.period_min`, for the trace);
- counts the steps on which some robot–obstacle pair (one geom on the robot's chain, the other
  not: self pairs are left out) is closer than the influence distance ``d_i``, for the time spent
  inside the zone where a collision limit acts (:attr:`CollisionAudit.influence_time`);
- scans MuJoCo's contacts (``data.contact``) for a penetrating one (``dist < 0``; a margin's
  contacts at positive distance do not count) that involves a geom of the robot's chain; a step
  with one adds ``Δt`` to the contact time, and the first and the deepest are kept.

A run *collided* when a monitored pair went below ``−tolerance`` (the penetration tolerance) or
when the robot touched an obstacle or itself (any contact of the robot: contacts MuJoCo filters,
parent–child and ``<exclude>``, never occur).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from redqp.collision.distance import PairDistances
from redqp.collision.pairs import GeomPair, adjacent_geoms, geom_label
from redqp.registry import COLLISION_INFLUENCE

#: Distances are evaluated up to this [m]: a run whose pairs all stay farther reports it.
AUDIT_CUTOFF = 10.0


def length_text(metres: float) -> str:
    """A length in the unit that reads best: ``1.85 m``, ``3.2 mm``, ``41 µm``."""
    for unit, scale in (("m", 1.0), ("mm", 1e-3), ("µm", 1e-6)):
        if abs(metres) >= scale:
            return f"{metres / scale:.3g} {unit}"
    return f"{metres / 1e-9:.3g} nm"


class CollisionAudit:
    """Distances of monitored pairs and the robot's contacts, over a run (see the module docstring).

    Args:
        model: The plant's model.
        robot_bodies: Ids of the bodies of the controlled chain.
        pairs: The monitored pairs.
        tolerance: Penetration [m] a monitored pair may reach before the run collided (≥ 0).
        influence: The influence distance ``d_i`` [m] whose zone :attr:`influence_time` measures.
    """

    def __init__(
        self, model: mujoco.MjModel, robot_bodies: Sequence[int] | frozenset[int], pairs: Sequence[GeomPair],
        tolerance: float, influence: float = COLLISION_INFLUENCE,
    ) -> None:  # fmt: skip
        self.model = model
        self.pairs = tuple(pairs)
        self.tolerance = float(tolerance)
        self.influence = float(influence)
        self.timestep = float(model.opt.timestep)
        self._distances = PairDistances(model, self.pairs, np.zeros(0, dtype=np.intp), AUDIT_CUTOFF)
        chain = np.zeros(model.nbody, dtype=bool)
        chain[list(robot_bodies)] = True
        self._robot_geom = chain[model.geom_bodyid]
        robot = self._robot_geom
        self._zone = [bool(robot[p.geom1] != robot[p.geom2]) for p in self.pairs]  # per pair (a list: read per step)
        #: Indices of the robot–obstacle pairs among :attr:`pairs` (the zone's pairs).
        self.obstacle_pairs = np.flatnonzero(self._zone)
        self.reset()

    def reset(self) -> None:
        """Forget everything seen (a new run)."""
        self.min_distance = math.nan if not self.pairs else math.inf
        self.min_pair = -1
        self.min_time = math.nan
        self.contact_steps = 0
        self.influence_steps = 0
        self.first_contact: tuple[str, str, float, float] | None = None  # labels, depth [m], t [s]
        self.deepest_contact: tuple[str, str, float, float] | None = None
        self.period_min = math.inf

    def start_period(self) -> None:
        """Start a control period: :attr:`period_min` restarts."""
        self.period_min = math.inf

    def check(
        self, data: mujoco.MjData, lower: Sequence[float] | None = None, order: Sequence[int] | None = None
    ) -> None:
        """Audit the state the last ``mj_step`` started from (its kinematics and contacts).

        With the pairs' lower bounds ``lower`` [m] at that state and their ``order`` (ascending,
        :class:`~redqp.collision.distance.PairBounds`), the pairs that cannot be the closest
        are not evaluated (:meth:`~redqp.collision.distance.PairDistances.smallest`): the same
        smallest distance and pair.
        """
        t = data.time - self.timestep
        if self.pairs:
            if lower is None or order is None:
                d = self._distances.distances(data)
                closest = -1
            else:
                d, closest = self._distances.smallest(data, lower, order)
            if d < self.period_min:
                self.period_min = d
            if d < self.min_distance:
                pair = self._distances.closest() if closest < 0 else closest
                self.min_distance, self.min_pair, self.min_time = d, pair, t
            if d < self.influence and self.obstacle_pairs.size and self._in_zone(data, closest):
                self.influence_steps += 1
        ncon = data.ncon
        if ncon:
            contacts = data.contact
            geoms = contacts.geom[:ncon]
            depths = contacts.dist[:ncon]
            robot = self._robot_geom[geoms].any(axis=1) & (depths < 0)
            if robot.any():
                self.contact_steps += 1
                hits = np.flatnonzero(robot)
                depths = depths[hits]
                j = int(np.argmin(depths))
                g1, g2 = (int(g) for g in geoms[hits[j]])
                record = (geom_label(self.model, g1), geom_label(self.model, g2), float(depths[j]), t)
                if self.first_contact is None:
                    self.first_contact = record
                if self.deepest_contact is None or record[2] < self.deepest_contact[2]:
                    self.deepest_contact = record

    def _in_zone(self, data: mujoco.MjData, closest: int) -> bool:
        """Whether a robot–obstacle pair is closer than ``d_i``, once the closest pair is.

        ``closest``: the closest pair found by the bounded pass (−1: every distance was evaluated);
        when it is a self pair, the pass left the others unevaluated, so they are evaluated now.
        """
        if closest >= 0:
            if self._zone[closest]:
                return True
            self._distances.distances(data)
        return bool(self._distances.distance[self.obstacle_pairs].min() < self.influence)

    @property
    def contact_time(self) -> float:
        """Simulated time [s] during which the robot had a contact."""
        return self.contact_steps * self.timestep

    @property
    def influence_time(self) -> float:
        """Simulated time [s] with a robot–obstacle pair closer than ``d_i`` (NaN: no such pair watched)."""
        return self.influence_steps * self.timestep if len(self.obstacle_pairs) else math.nan

    def collided(self) -> bool:
        """A monitored pair below ``−tolerance``, or a contact of the robot."""
        return self.min_distance < -self.tolerance or self.first_contact is not None

    def detail(self) -> str:
        """Why the run collided, naming the pair, the depth and the time (empty when it did not)."""
        parts = []
        if self.min_distance < -self.tolerance:
            pair = self.pairs[self.min_pair]
            parts.append(
                f"pair {pair.label} penetrated {length_text(-self.min_distance)} at t = {self.min_time:.3f} s "
                f"(tolerance {length_text(self.tolerance)})"
            )
        if self.first_contact is not None and self.deepest_contact is not None:
            a, b, depth, t = self.first_contact
            _, _, deepest, _ = self.deepest_contact
            parts.append(
                f"contact {a} – {b} from t = {t:.3f} s (depth {length_text(max(-depth, 0.0))}, deepest contact "
                f"{length_text(max(-deepest, 0.0))}, {self.contact_time:.3g} s in contact)"
            )
        return "collided: " + "; ".join(parts) if parts else ""

    def summary(self) -> dict[str, Any]:
        """What the trace records: the smallest distance, its pair and time, the contact and influence times.

        Distances in m, times in s; ``influence`` is ``d_i``, ``influence_time`` the time a
        robot–obstacle pair spent closer than it.
        """
        pair = self.pairs[self.min_pair].label if self.min_pair >= 0 else ""
        min_distance = self.min_distance if math.isfinite(self.min_distance) else math.nan
        return {
            "min_distance": min_distance,
            "min_pair": pair,
            "min_time": self.min_time,
            "contact_time": self.contact_time,
            "influence": self.influence,
            "influence_time": self.influence_time,
            "collided": self.collided(),
            "detail": self.detail(),
            "pairs": [p.label for p in self.pairs],
        }


@dataclass(frozen=True)
class Touch:
    """Two bodies in contact: their names, the deepest penetration [m] and how many contacts."""

    body1: str
    body2: str
    depth: float
    contacts: int
    adjacent: bool


def robot_contacts(
    model: mujoco.MjModel, data: mujoco.MjData, robot_bodies: Sequence[int] | frozenset[int]
) -> list[Touch]:
    """The body pairs in contact in ``data`` (after ``mj_forward``) that involve the robot's chain.

    Only penetrating contacts count (``dist < 0``; a margin's contacts at positive distance do
    not). ``adjacent`` says whether the pair is one the collision pairs leave out (the same rigid
    body or parent and child, :func:`redqp.collision.pairs.adjacent_geoms`), i.e. one no collision
    constraint can keep apart. Ordered by body names.
    """
    chain = frozenset(int(b) for b in robot_bodies)
    found: dict[tuple[int, int], list[tuple[float, bool]]] = {}
    for k in range(data.ncon):
        contact = data.contact[k]
        if contact.dist >= 0:
            continue
        g1, g2 = (int(g) for g in contact.geom)
        b1, b2 = int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2])
        if b1 not in chain and b2 not in chain:
            continue
        key = (min(b1, b2), max(b1, b2))
        found.setdefault(key, []).append((float(contact.dist), adjacent_geoms(model, g1, g2)))
    out = []
    for (b1, b2), hits in found.items():
        names = sorted((model.body(b1).name or "world", model.body(b2).name or "world"))
        depth = -min(dist for dist, _ in hits)
        out.append(Touch(names[0], names[1], depth, len(hits), all(adj for _, adj in hits)))
    return sorted(out, key=lambda t: (t.body1, t.body2))
