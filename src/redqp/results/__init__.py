"""Results of runs: metrics of a trace, the results folder, and executing a plan into it."""

from redqp.results.metrics import RunMetrics, compute_metrics
from redqp.results.store import COLUMN_DOCS, COLUMNS, ResultsStore

__all__ = ["COLUMNS", "COLUMN_DOCS", "ResultsStore", "RunMetrics", "compute_metrics"]
