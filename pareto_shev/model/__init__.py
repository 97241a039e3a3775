"""The physical model: driving cycles (with the shipped data), vehicle, engine, battery and the plant."""
