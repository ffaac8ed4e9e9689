"""Child networks: the search space (paper Table 1), architectures, the builder, BC training."""
