"""Configuration: the parameter dataclasses, the weight triple and the scenario (TOML)."""
