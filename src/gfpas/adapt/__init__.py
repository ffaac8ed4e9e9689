"""Safe policy adaptation: population rollouts, lifetime safety accounting, convergence."""
