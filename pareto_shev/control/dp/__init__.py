"""Dynamic programming over SOC (and the engine's state): the fuel-optimal split, its end conditions, kernels."""
