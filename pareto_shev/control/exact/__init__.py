"""The exact (nonconvex) horizon problem and the NMPC that solves it every step (IPOPT through casadi)."""
