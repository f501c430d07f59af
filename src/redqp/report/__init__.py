"""Reports of a results folder: metadata, the paper's claims, figures, Markdown and HTML."""

from redqp.report.render import load_results, render_report

__all__ = ["load_results", "render_report"]
