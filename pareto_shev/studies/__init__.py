"""Studies of many runs: the results directory, the parallel runner, sweeps, refinement, schedule fits,
the baselines study and the IPOPT check."""
