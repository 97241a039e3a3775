"""Who decides the engine's on/off over the horizon: the DP plan, the MIQP, the sequences' brute force."""
