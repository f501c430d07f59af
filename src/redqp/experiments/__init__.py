"""Predefined experiments: the paper's three, on reconstructed parameters."""

from redqp.experiments.paper import PAPER_ALPHAS, PAPER_EXPERIMENTS, paper_alphas, paper_config_path, paper_run

__all__ = ["PAPER_ALPHAS", "PAPER_EXPERIMENTS", "paper_alphas", "paper_config_path", "paper_run"]
