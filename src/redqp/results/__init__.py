"""Results of runs: metrics of a trace, the results folder, and executing a plan into it."""

from redqp.results.columns import COLUMNS, RESULT_COLUMNS
from redqp.results.metrics import RunMetrics, compute_metrics
from redqp.results.store import ResultsStore

__all__ = ["COLUMNS", "RESULT_COLUMNS", "ResultsStore", "RunMetrics", "compute_metrics"]
