"""Executing a plan of runs into a results folder (batching, tasks, local processes or Dask)."""
