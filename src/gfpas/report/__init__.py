"""Tables and plots built from the MLflow store, beside the paper's figures."""
