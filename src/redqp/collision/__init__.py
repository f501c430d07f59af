"""Collisions: which geom pairs are watched, their signed distances and Jacobians, the scene."""

from redqp.collision.distance import PairDistances
from redqp.collision.pairs import GeomPair, chain_bodies, resolve_pairs

__all__ = ["GeomPair", "PairDistances", "chain_bodies", "resolve_pairs"]
