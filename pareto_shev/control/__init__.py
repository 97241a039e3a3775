"""Controllers: the horizon problem, its solvers, the MOMPC, weight policies, the exact problem and NMPC."""
