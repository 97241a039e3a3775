"""Writing files safely: through a temporary file and a rename, naming the file when the disk refuses.

Every file the package writes goes through :func:`write_with` (or its text and bytes forms): a
killed process leaves the old file or the new one, never a torn one; a failed write (a full disk,
a quota, a permission) removes its temporary file and raises an ``OSError`` whose ``filename`` is
the file that was being written, so the message a user reads says which file could not be written.
"""

from __future__ import annotations

import contextlib
import os
import re
from collections.abc import Callable
from pathlib import Path

TEMP_PATTERN = re.compile(r"^\..+\.\d+\.tmp(\.[A-Za-z0-9]+)?$")
"""The names of this module's temporary files (``.NAME.PID.tmp.SUFFIX``), so a folder's owner can find its own."""


def temp_path(path: Path) -> Path:
    """The temporary file a write of ``path`` goes through (hidden, the process id in it, the same suffix,
    so that writers that infer a format from the name, such as matplotlib's, still do)."""
    return path.with_name(f".{path.name}.{os.getpid()}.tmp{path.suffix}")


def write_with(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp)`` to make the file, then move it to ``path`` (the old file stays until then).

    Raises
    ------
    OSError
        With ``filename`` set to ``path`` when writing or moving fails; the temporary file is removed.
    """
    path = Path(path)
    tmp = temp_path(path)
    try:
        write(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise OSError(exc.errno, exc.strerror or type(exc).__name__, str(path)) from None
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    return path


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`write_with`)."""
    return write_with(path, lambda tmp: tmp.write_bytes(data))


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`write_with`)."""
    return write_with(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
