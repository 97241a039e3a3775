"""The horizon QP: its decisions and step parameters, the problem built from them, its compiled lines."""
