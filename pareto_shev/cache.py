"""The one cache scheme of the package: keys from content, a code fingerprint, bounded stores.

Every compiled or derived structure (the cvxpy map, the dense structure, controllers, prices of
charge, exact problems) is found by :func:`content_key` of the data it is built from: frozen
dataclasses field by field, arrays in full, floats by their exact bits, plus the fingerprint of
the package's own source and data (:func:`code_fingerprint`). Nothing is keyed by a printed
``repr``, a ``str`` of a cvxpy expression (which abbreviates matrices) or an ``id()``.

:class:`MemoryCache` is a bounded LRU store per process; :func:`disk_dir` is where structures
that are worth keeping between processes live (the platform's user cache directory, or
``$PARETO_SHEV_CACHE_DIR``; empty disables it). On disk only open formats are written (``.npz``
read with ``allow_pickle=False``, JSON) into the cache's own marked subfolder (:func:`entries_dir`), an
entry's metadata carries its arrays' digest (a damaged entry is discarded with a warning and rebuilt),
and :func:`trim_disk` keeps the entries under a size bound, deleting nothing that is not one.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import functools
import hashlib
import io
import json
import math
import os
import re
import sys
import warnings
from collections import OrderedDict
from collections.abc import Callable, Hashable
from pathlib import Path
from typing import Any, Generic, TypeVar

import numpy as np

from pareto_shev._version import __version__
from pareto_shev.files import TEMP_PATTERN, write_bytes, write_text

PACKAGE_DIR = Path(__file__).resolve().parent
FINGERPRINT_SUFFIXES = (".py", ".csv", ".toml", ".j2", ".json", ".npz", ".md", ".txt")
"""The files whose content makes the code fingerprint: source, shipped data and templates."""

DISK_LIMIT_BYTES = 256 * 1024 * 1024
"""Size bound of the cache's entries on disk; the least recently used entries go first."""
ENTRIES_FOLDER = "pareto-shev-cache-v1"
"""The cache's own subfolder of :func:`disk_dir`: the only folder it writes into or deletes from."""
ENTRY_NAME = re.compile(r"^[a-z]+-[0-9a-f]{16,64}$")
"""The name of a cache entry (``KIND-HEXKEY``), the stem of its ``.npz`` and ``.json``."""
ENTRY_FILE = re.compile(r"^[a-z]+-[0-9a-f]{16,64}\.(npz|json)$")
CACHEDIR_TAG = (
    "Signature: 8a477f597d28d172789f06886806bc55\n"
    "# This file is a cache directory tag created by pareto-shev (its compiled controller structures).\n"
    "# For information about cache directory tags, see https://bford.info/cachedir/\n"
)

T = TypeVar("T")


@functools.cache
def code_fingerprint() -> str:
    """SHA-256 (16 hex digits) of the package's source and data files, computed once per process.

    Two copies of the package that differ in one line of one file have different fingerprints,
    so a result (a stored run, a cached structure) is reused only by the code that made it.
    """
    digest = hashlib.sha256(__version__.encode())
    for path in sorted(PACKAGE_DIR.rglob("*")):
        if path.is_file() and path.suffix in FINGERPRINT_SUFFIXES and "__pycache__" not in path.parts:
            digest.update(str(path.relative_to(PACKAGE_DIR)).encode())
            digest.update(b"\0")
            digest.update(path.read_bytes())
            digest.update(b"\0")
    return digest.hexdigest()[:16]


def canonical(value: Any) -> Any:
    """A JSON-able form of ``value`` that keeps every bit of its content.

    Floats become their exact hexadecimal form (``float.hex``), arrays their dtype, shape and
    values in full, dataclasses their class name and every field, mappings their sorted items.

    Raises
    ------
    TypeError
        For a value whose content cannot be read (an arbitrary object): keys must not fall back
        to ``repr``.
    """
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, enum.Enum):
        return ["enum", type(value).__name__, canonical(value.value)]
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        return ["f", f.hex() if math.isfinite(f) else repr(f)]
    if isinstance(value, np.ndarray):
        digest = hashlib.sha256(np.ascontiguousarray(value).tobytes()).hexdigest()
        return ["nd", str(value.dtype), list(value.shape), digest]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {f.name: canonical(getattr(value, f.name)) for f in dataclasses.fields(value)}
        return ["dc", type(value).__qualname__, fields]
    if isinstance(value, dict):
        return ["map", sorted(([canonical(k), canonical(v)] for k, v in value.items()), key=json.dumps)]
    if isinstance(value, (list, tuple)):
        return [canonical(v) for v in value]
    raise TypeError(f"cache key: cannot key on a {type(value).__name__} by its content")


def content_key(kind: str, *parts: Any) -> str:
    """The key of a ``kind`` of structure built from ``parts`` by this code (SHA-256 hex)."""
    doc = [kind, code_fingerprint(), [canonical(p) for p in parts]]
    return hashlib.sha256(json.dumps(doc, separators=(",", ":")).encode()).hexdigest()


class MemoryCache(Generic[T]):
    """A bounded least-recently-used store of one kind of structure, keyed by :func:`content_key`."""

    def __init__(self, kind: str, size: int = 16) -> None:
        if size < 1:
            raise ValueError(f"cache size must be >= 1, got {size!r}")
        self.kind = kind
        self.size = size
        self._items: OrderedDict[str, T] = OrderedDict()

    def key(self, *parts: Any) -> str:
        return content_key(self.kind, *parts)

    def get(self, key: Hashable) -> T | None:
        item = self._items.get(key)  # type: ignore[arg-type]
        if item is not None:
            self._items.move_to_end(key)  # type: ignore[arg-type]
        return item

    def put(self, key: str, item: T) -> T:
        self._items[key] = item
        self._items.move_to_end(key)
        while len(self._items) > self.size:
            self._items.popitem(last=False)
        return item

    def get_or_build(self, key: str, build: Callable[[], T]) -> T:
        """The item under ``key``, built (and stored) when absent."""
        item = self.get(key)
        return item if item is not None else self.put(key, build())

    def clear(self) -> None:
        self._items.clear()

    def __len__(self) -> int:
        return len(self._items)


def disk_dir() -> Path | None:
    """The root under which structures are kept between processes: ``$PARETO_SHEV_CACHE_DIR`` (empty:
    nowhere), else the platform's user cache directory (``$XDG_CACHE_HOME`` or ``~/.cache`` on Linux,
    ``~/Library/Caches`` on macOS, ``%LOCALAPPDATA%`` on Windows) under ``pareto-shev``.

    The entries themselves live in :func:`entries_dir`, a marked subfolder of it: the root may be a
    folder of the user's, and nothing of the user's is ever touched.
    """
    env = os.environ.get("PARETO_SHEV_CACHE_DIR")
    if env is not None:
        return Path(env) if env else None
    if sys.platform == "darwin":
        base = Path.home() / "Library" / "Caches"
    elif os.name == "nt":
        base = Path(os.environ.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "pareto-shev"


def entries_dir() -> Path | None:
    """The cache's own folder, ``<disk_dir>/{ENTRIES_FOLDER}`` with a ``CACHEDIR.TAG`` (the Cache Directory
    Tagging convention, so backup tools skip it); None when there is no disk cache."""
    root = disk_dir()
    return None if root is None else root / ENTRIES_FOLDER


def _ensure_entries_dir() -> Path | None:
    folder = entries_dir()
    if folder is None:
        return None
    folder.mkdir(parents=True, exist_ok=True)
    tag = folder / "CACHEDIR.TAG"
    if not tag.is_file():
        write_text(tag, CACHEDIR_TAG)
    return folder


def is_entry_file(name: str) -> bool:
    """Whether a file of that name is one this cache writes (an entry's ``.npz``/``.json`` or a temporary of one)."""
    if ENTRY_FILE.match(name):
        return True
    return bool(TEMP_PATTERN.match(name)) and bool(ENTRY_FILE.match(name[1:].rsplit(".", 3)[0]))


class CacheWarning(UserWarning):
    """A damaged cache entry was discarded (it is rebuilt)."""


def save_arrays(name: str, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> Path | None:
    """Write ``name.npz`` (arrays) and ``name.json`` (metadata and the npz's SHA-256) into :func:`entries_dir`,
    atomically.

    Returns the path of the ``.npz``, or None when there is no disk cache or it cannot be written
    (a read-only home, a full disk: the caller simply compiles per process).

    Raises
    ------
    ValueError
        When ``name`` is not an entry name (``KIND-HEX``, see ``ENTRY_NAME``).
    """
    if not ENTRY_NAME.match(name):
        raise ValueError(f"cache entry name must match {ENTRY_NAME.pattern}, got {name!r}")
    try:
        folder = _ensure_entries_dir()
        if folder is None:
            return None
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        data = buf.getvalue()
        doc = {"meta": meta, "npz_sha256": hashlib.sha256(data).hexdigest()}
        npz = write_bytes(folder / f"{name}.npz", data)
        write_text(folder / f"{name}.json", json.dumps(doc))  # the metadata last: it marks the entry complete
        trim_disk(folder)
        return npz
    except OSError:
        return None


def load_arrays(name: str) -> tuple[dict[str, np.ndarray], dict[str, Any]] | None:
    """The arrays and metadata :func:`save_arrays` wrote under ``name``, or None when absent.

    A damaged entry (unreadable, its npz not the one its metadata names by digest, a bad zip member) is
    deleted with a one-line :class:`CacheWarning` and reads as absent, so the caller rebuilds and replaces it.
    """
    folder = entries_dir()
    if folder is None or not ENTRY_NAME.match(name):
        return None
    npz, doc = folder / f"{name}.npz", folder / f"{name}.json"
    if not (npz.is_file() and doc.is_file()):
        return None
    try:
        data = npz.read_bytes()
        entry = json.loads(doc.read_text(encoding="utf-8"))
        if not isinstance(entry, dict) or not isinstance(entry.get("meta"), dict):
            raise ValueError("its metadata is not an entry's")
        if entry.get("npz_sha256") != hashlib.sha256(data).hexdigest():
            raise ValueError("its arrays do not match their digest")
        with np.load(io.BytesIO(data), allow_pickle=False) as stored:
            arrays = {k: stored[k] for k in stored.files}
    except OSError:
        return None  # unreadable now (permissions, a race with another process): compile, leave it alone
    except Exception as exc:  # noqa: BLE001 - any damage of our own file: discard it and rebuild
        discard_entry(name, f"{type(exc).__name__}: {exc}")
        return None
    with contextlib.suppress(OSError):
        os.utime(npz)  # recently used: trimmed last
    return arrays, entry["meta"]


def discard_entry(name: str, why: str) -> None:
    """Delete a damaged entry's files, with a one-line :class:`CacheWarning` saying which and why."""
    folder = entries_dir()
    if folder is None or not ENTRY_NAME.match(name):
        return
    warnings.warn(
        f"cache: discarded damaged entry {folder / name}.npz ({why}); it is rebuilt", CacheWarning, stacklevel=3
    )
    for suffix in (".npz", ".json"):
        with contextlib.suppress(OSError):
            (folder / f"{name}{suffix}").unlink()


def trim_disk(folder: Path, limit_bytes: int = DISK_LIMIT_BYTES) -> None:
    """Delete the least recently used entries of the cache's ``folder`` until its entries take at most
    ``limit_bytes``; files that are not the cache's own (:func:`is_entry_file`) are neither counted nor touched."""
    try:
        files = [p for p in folder.iterdir() if is_entry_file(p.name) and p.is_file() and not p.is_symlink()]
        stats = {p: p.stat() for p in files}
    except OSError:
        return
    total = sum(s.st_size for s in stats.values())
    for p in sorted(files, key=lambda p: stats[p].st_mtime):
        if total <= limit_bytes:
            break
        try:
            p.unlink()
            total -= stats[p].st_size
        except OSError:
            pass
