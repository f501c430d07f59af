"""Predefined experiments: the paper's three, on reconstructed parameters."""

from redqp.experiments.paper import PAPER_EXPERIMENTS, paper_alphas, paper_run

__all__ = ["PAPER_EXPERIMENTS", "paper_alphas", "paper_run"]
