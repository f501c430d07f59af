"""Results of runs: the results row, metrics of a trace, the results folder and its typed table."""

from redqp.results.columns import COLUMNS, RESULT_COLUMNS
from redqp.results.metrics import RunMetrics, compute_metrics
from redqp.results.store import ResultsStore

__all__ = ["COLUMNS", "RESULT_COLUMNS", "ResultsStore", "RunMetrics", "compute_metrics"]
