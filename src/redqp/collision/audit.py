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

The batched engine checks the audits of its plants together (:class:`BatchAudit`), counting with
the same rule (:meth:`CollisionAudit._record`, :meth:`CollisionAudit._contacts`) from the same
numbers.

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
import mujoco.batch
import numpy as np
from numpy.typing import NDArray

from redqp.collision.distance import BOUND_MARGIN, PairBounds, PairDistances
from redqp.collision.pairs import GeomPair, adjacent_geoms, geom_label
from redqp.registry import COLLISION_INFLUENCE

IntArray = NDArray[np.intp]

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

    def check(self, data: mujoco.MjData) -> None:
        """Audit the state the last ``mj_step`` started from (its kinematics and contacts), every pair evaluated."""
        t = data.time - self.timestep
        if self.pairs:
            d, closest = self._distances.distances(data)
            inside = (
                d < self.influence
                and self.obstacle_pairs.size > 0
                and (self._zone[closest] or bool(self._distances.distance[self.obstacle_pairs].min() < self.influence))
            )
            self._record(t, d, closest, inside)
        if data.ncon:
            self._contacts(data, t)

    def _record(self, t: float, d: float, closest: int, inside: bool) -> None:
        """Count a step at ``t`` [s] whose smallest distance is ``d`` [m], of pair ``closest``.

        ``inside``: whether some robot–obstacle pair is closer than ``d_i`` (the influence zone).
        """
        if d < self.period_min:
            self.period_min = d
        if d < self.min_distance:
            self.min_distance, self.min_pair, self.min_time = d, closest, t
        if inside:
            self.influence_steps += 1

    def _contacts(self, data: mujoco.MjData, t: float) -> None:
        """Count a step at ``t`` [s] with a penetrating contact of the robot in ``data``; keep the first and deepest."""
        ncon = data.ncon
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


class BatchAudit:
    r"""The audits of the simulations of a persistent :class:`mujoco.batch.Batch`, checked together after each step.

    Each simulation's :class:`CollisionAudit` counts what :meth:`CollisionAudit.check` counts, from
    the same numbers: its smallest distance, that pair, whether a robot–obstacle pair is within
    ``d_i``, and its contacts. Which distances need an ``mj_geomDistance`` call (on a scratch
    ``MjData`` given the simulation's geom frames, on its audit's model) is decided over the whole
    batch by lower bounds ``d̲ᵢₖ ≤ dᵢₖ`` [m] of each simulation ``i`` and pair ``k``, carried from
    check to check: a distance evaluated becomes the pair's bound, and between checks every bound
    falls by how far the pair's geoms moved
    (:meth:`~redqp.collision.distance.PairBounds.motion`; ``−∞`` before the first check). With
    ``m`` = :data:`~redqp.collision.distance.BOUND_MARGIN` (far above the bounds' round-off and
    MuJoCo's accuracy), in rounds:

    1. the pair of the smallest bound ``k₀ = argminₖ d̲ᵢₖ``, whose distance ``δᵢ = dᵢₖ₀`` bounds the
       smallest from above;
    2. every other pair unless ``d̲ᵢₖ > δᵢ + m`` (it is farther than ``δᵢ``), all of them when
       ``δᵢ`` is the cutoff (a farther pair would tie): the smallest distance and its pair (the
       first of ties) are those of every pair's distance;
    3. when that pair is within ``d_i`` but not a robot–obstacle pair, the robot–obstacle pairs not
       yet evaluated unless ``d̲ᵢₖ > d_i + m``: the zone as all of them decide it.

    The audits must all watch the same pairs (or none), on models of their pairs' geoms
    (:meth:`of`).

    Args:
        audits: Per simulation of ``batch``, its audit (``None``: not audited).
        batch: The simulations, persistent (their contacts are read from each one's ``MjData``).
        bounds: The watched pairs' bounds.
    """

    def __init__(self, audits: Sequence[CollisionAudit | None], batch: mujoco.batch.Batch, bounds: PairBounds) -> None:
        self.audits = list(audits)
        self.batch = batch
        self.bounds = bounds
        watching = [a for a in self.audits if a is not None and a.pairs]
        pairs = watching[0].pairs if watching else ()
        self._geoms = [(p.geom1, p.geom2) for p in pairs]
        self._models = [a.model if a is not None else batch.model for a in self.audits]
        self._zone = np.array(watching[0]._zone if watching else [], dtype=bool)  # (p,) the robot–obstacle pairs
        self._zone_all, self._zone_any = bool(self._zone.all()), bool(self._zone.any())
        self._influence = np.array([a.influence if a is not None else np.inf for a in self.audits])
        influences = {a.influence for a in watching}
        self._one_influence = influences.pop() if len(influences) == 1 else None  # (a number: the usual batch)
        #: (B,) whether each simulation's audit watches the pairs.
        self.watching = np.array([a is not None and bool(a.pairs) for a in self.audits])
        self._time, self._ncon = batch.bind("time"), batch.bind("ncon")
        self._xpos, self._xmat = batch.bind("geom_xpos"), batch.bind("geom_xmat")
        self._frames = list(zip(self._xpos, self._xmat, strict=True))  # (views, per simulation)
        self._scratch = mujoco.MjData(batch.model)  # one simulation's geom frames (never a contact)
        self._whole = mujoco.MjData(batch.model)  # one simulation's MjData, when it has contacts
        #: (B, p) each pair's lower bound [m] at the geom frames of the last check.
        self.lower = np.full((len(self.audits), len(pairs)), -np.inf)
        self._last = (np.array(self._xpos), np.array(self._xmat))  # those frames
        self._all = np.arange(len(self.audits))

    @classmethod
    def of(cls, audits: Sequence[CollisionAudit | None], batch: mujoco.batch.Batch) -> BatchAudit | None:
        """The audits checked together, when those with pairs watch the same ones on their geoms (else ``None``)."""
        watched = {tuple((p.geom1, p.geom2) for p in a.pairs) for a in audits if a is not None and a.pairs}
        if len(watched) != 1:
            return None
        bounds = PairBounds(batch.model, np.array(next(iter(watched)), dtype=np.intp))
        if not all(bounds.fits(a.model) for a in audits if a is not None):  # (each plant's own geoms)
            return None
        if len({tuple(a._zone) for a in audits if a is not None and a.pairs}) != 1:  # (one robot: one zone)
            return None
        return cls(audits, batch, bounds)

    def check(self, sims: Sequence[int]) -> None:
        """Audit each simulation of ``sims`` on the state its last ``mj_step`` started from (class docstring)."""
        audits, times = self.audits, self._time.tolist()
        watching = self.watching
        xpos, xmat = self._xpos, self._xmat
        last_xpos, last_xmat = self._last
        self.lower -= self.bounds.motion(xpos, xmat, last_xpos, last_xmat)  # (every simulation: its frames')
        np.copyto(last_xpos, xpos)
        np.copyto(last_xmat, xmat)
        if len(sims) == len(audits) and watching.all():
            watched, rows = list(sims), self._all
        else:
            watched = [i for i in sims if watching[i]]
            rows = np.array(watched, dtype=np.intp)
        if watched:
            found = self._smallest(watched, rows)
            for i, d, closest, inside in zip(watched, *found, strict=True):
                audit = audits[i]
                if audit is not None:  # (always: a watching simulation's)
                    audit._record(times[i] - audit.timestep, d, closest, inside)
        touching = np.flatnonzero(self._ncon).tolist()  # (the simulations MuJoCo found contacts in)
        if touching and len(sims) != len(audits):
            touching = sorted(set(touching).intersection(sims))
        for i in touching:
            audit = audits[i]
            if audit is not None:
                audit._contacts(self.batch.get_data(i, self._whole), times[i] - audit.timestep)

    def _smallest(self, sims: list[int], rows: IntArray) -> tuple[list[float], list[int], list[bool]]:
        """Per simulation of ``sims`` (``rows`` of the batch): its smallest distance [m], that pair, if in the zone.

        The distances evaluated become their pairs' bounds (:attr:`lower`).
        """
        bound = self.lower
        lower = bound[rows]  # (s, p)
        index = self._all if len(sims) == len(self.audits) else np.arange(len(sims))
        first = lower.argmin(axis=1)
        upper = np.array(self._evaluate(sims, first.tolist()))
        bound[rows, first] = upper
        more = ~(lower > (upper + BOUND_MARGIN)[:, None]) | (upper >= AUDIT_CUTOFF)[:, None]
        more[index, first] = False
        distance = None  # (s, p) the distances evaluated (inf: not), once more than the first are
        smallest, closest = upper, first
        if more.any():
            distance = np.full(lower.shape, np.inf)
            distance[index, first] = upper
            at, pair = np.nonzero(more)
            distance[at, pair] = bound[rows[at], pair] = self._evaluate([sims[j] for j in at.tolist()], pair.tolist())
            smallest, closest = distance.min(axis=1), distance.argmin(axis=1)
        near = smallest < (self._influence[rows] if self._one_influence is None else self._one_influence)
        if self._zone_all or not self._zone_any:  # (the zone: the closest pair's, or none)
            return smallest.tolist(), closest.tolist(), (near if self._zone_all else np.zeros_like(near)).tolist()
        inside = near & self._zone[closest]
        undecided = near & ~inside  # (closest: a pair outside the zone)
        if undecided.any():
            if distance is None:
                distance = np.full(lower.shape, np.inf)
                distance[index, first] = upper
            influence = self._influence[rows]
            unknown = undecided[:, None] & self._zone & np.isinf(distance)
            unknown &= ~(lower > influence[:, None] + BOUND_MARGIN)
            at, pair = np.nonzero(unknown)
            distance[at, pair] = bound[rows[at], pair] = self._evaluate([sims[j] for j in at.tolist()], pair.tolist())
            inside |= undecided & (distance[:, self._zone] < influence[:, None]).any(axis=1)
        return smallest.tolist(), closest.tolist(), inside.tolist()

    def _evaluate(self, sims: list[int], pairs: list[int]) -> list[float]:
        """``mj_geomDistance`` of pair ``pairs[j]`` in simulation ``sims[j]`` [m] (grouped by simulation)."""
        data, frames, models, geoms = self._scratch, self._frames, self._models, self._geoms
        xpos, xmat = data.geom_xpos, data.geom_xmat
        geom_distance = mujoco.mj_geomDistance
        out = []
        last, model = -1, models[0]
        for i, k in zip(sims, pairs, strict=True):
            if i != last:  # (the simulation's geom frames, once for its calls)
                xpos[:], xmat[:] = frames[i]
                model, last = models[i], i
            g1, g2 = geoms[k]
            out.append(geom_distance(model, data, g1, g2, AUDIT_CUTOFF, None))
        return out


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
