"""MLflow tracking: one store, run lifecycle, sweep parent/child runs, the metric registry."""
