"""Powertrain files: the TOML format and the importers and writers of other tools' vehicles."""
