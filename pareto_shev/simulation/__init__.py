"""The closed loop: trajectory recording, objectives and the run summary, provenance, run files."""
