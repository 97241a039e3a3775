"""The horizon QP's solvers: cvxpy with Clarabel, the compiled Clarabel path, the dense DAQP backend."""
