"""Analysis of results tables: Pareto kernels (numpy only) and fronts per group with their knee."""
