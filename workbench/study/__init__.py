"""Dataset studies: per-bond morphology, the tidy table, summary, plots, report and sweeps."""
