"""Reports of a results folder: metadata, the paper's claims, figures, Markdown and HTML."""

from redqp.report.data import load_results
from redqp.report.render import render_report

__all__ = ["load_results", "render_report"]
