"""``redqp bench``: the control step timed side by side with its peers, and its report.

- :mod:`.cases` defines the models, runs and outer loops measured;
- :mod:`.timing` times small functions (interleaved samples, medians, 99th percentiles);
- :mod:`.rows` holds the tidy result rows, the ratios and the targets derived from them;
- :mod:`.suite` runs every measurement into one JSON document with its ratios and targets;
- :mod:`.report` turns that document into ``README.md`` (the tables of :mod:`.tables`, the notes
  of :mod:`.obstacles` on the targets not met) and the plot of :mod:`.plot`.
"""

from redqp.bench.suite import TARGETS, BenchOptions, options, run_benchmark

__all__ = ["TARGETS", "BenchOptions", "options", "run_benchmark"]
