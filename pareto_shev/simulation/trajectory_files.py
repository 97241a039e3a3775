"""A run's trajectory on disk for a results directory: numpy's ``.npz`` (a zip of ``.npy`` arrays), no pickle.

Numbers are stored as float64 in full (no text formatting: writing is a memory copy and a fast
deflate), the solver status as text, the fallback flag as 1/0 with NaN where a row has none (the
last sample). It reads back with ``allow_pickle=False`` into the same table the run produced
(those columns), and any reader of npz (numpy, or a zip tool and any ``.npy`` reader) opens it.
"""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pandas as pd

TEXT_COLUMNS = ("solver_status",)
FLAG_COLUMNS = ("fallback", "accel_cut", "engine_on")


def to_npz_bytes(trajectory: pd.DataFrame, columns: tuple[str, ...]) -> bytes:
    """The ``columns`` of ``trajectory`` as npz bytes (deflate level 1: a run's is about 0.1 MB)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        for name in columns:
            col = trajectory[name]
            if name in TEXT_COLUMNS:
                values = col.fillna("").astype(str).to_numpy(dtype=str)
            elif name in FLAG_COLUMNS:
                values = col.astype("float64").to_numpy(dtype=float, na_value=np.nan)
            else:
                values = col.to_numpy(dtype=float, na_value=np.nan)
            with zf.open(f"{name}.npy", "w") as fh:
                np.lib.format.write_array(fh, np.ascontiguousarray(values), allow_pickle=False)
    return buf.getvalue()


def from_npz_bytes(data: bytes) -> pd.DataFrame:
    """The table :func:`to_npz_bytes` wrote.

    Raises
    ------
    ValueError, OSError, zipfile.BadZipFile
        For damaged bytes (the caller names the file).
    """
    with np.load(io.BytesIO(data), allow_pickle=False) as npz:
        columns = {name: npz[name] for name in npz.files}
    frame = pd.DataFrame(columns)
    for name in TEXT_COLUMNS:
        if name in frame:
            frame[name] = frame[name].astype(object).where(frame[name] != "", None)
    for name in FLAG_COLUMNS:
        if name in frame:
            frame[name] = frame[name].map(lambda x: pd.NA if np.isnan(x) else bool(x)).astype("boolean")
    return frame


def check_npz_bytes(data: bytes) -> str | None:
    """Why ``data`` is not a readable npz (None when every member's CRC holds)."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            bad = zf.testzip()
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        return type(exc).__name__
    return f"member {bad} is damaged" if bad else None
