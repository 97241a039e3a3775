"""``pareto-shev powertrain import-fastsim``: write a FASTSim vehicle as a powertrain file a user can read and
edit (``model.files.fastsim_import`` makes the text; this checks that it loads before it is written)."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

from pareto_shev.errors import ConfigError
from pareto_shev.files import write_text
from pareto_shev.model.files.fastsim_import import (
    FastsimImportOptions,
    ImportedVehicle,
    fastsim_resource,
    fastsim_to_powertrain,
    read_fastsim_yaml,
)
from pareto_shev.model.files.powertrain_file import FASTSIM_PREFIX, powertrain_from_data


def import_fastsim(
    vehicle: str | Path,
    out: str | Path | None = None,
    *,
    options: FastsimImportOptions | None = None,
    overwrite: bool = False,
) -> tuple[Path, ImportedVehicle]:
    """Write the powertrain file of a FASTSim vehicle (a YAML path, or ``fastsim:NAME`` for one shipped in the
    installed ``fastsim``) and check that it loads.

    Parameters
    ----------
    vehicle : the FASTSim file, or ``fastsim:NAME``.
    out : the powertrain file to write [default: ``NAME.toml`` in the current directory, NAME the powertrain's].
    options : what FASTSim does not say (:class:`FastsimImportOptions`).
    overwrite : replace an existing ``out`` (else an existing file is an error: it may be someone's).

    Returns
    -------
    (path written, the import with its not-carried list)
    """
    text = str(vehicle)
    if text.startswith(FASTSIM_PREFIX):
        data, raw, source = fastsim_resource(text.removeprefix(FASTSIM_PREFIX))
    else:
        data, raw = read_fastsim_yaml(Path(text))
        source = Path(text).name
    imported = fastsim_to_powertrain(data, source, raw, options)
    parsed = tomllib.loads(imported.toml)
    path = Path(out) if out is not None else Path(f"{parsed['name']}.toml")
    if os.path.lexists(path) and not overwrite:  # a dangling link too: writing would replace it
        raise ConfigError(f"out: {str(path)!r} exists (give another file, or overwrite it on purpose)")
    powertrain_from_data(parsed, path)  # the file a user gets loads: checked before it is written
    write_text(path, imported.toml + "\n")
    return path, imported
