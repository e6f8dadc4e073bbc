"""Run output: gauges, the run writer (HDF5, CSV, summary, plots)."""
