"""Files written whole or not at all: a kill at any moment leaves the old file or the new one.

``write(tmp)`` fills a temporary file beside the target, ``.<stem>.<pid>.tmp<suffix>`` (same
folder, so the rename cannot cross file systems; the suffix kept for writers that read it, such
as matplotlib's ``savefig``), which is flushed to disk and then ``os.replace``d over the
target, an atomic rename on POSIX and Windows. A kill mid-write leaves at most that temporary
file, which readers ignore and a resuming run finds by :data:`TMP` in its name and deletes.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

TMP = ".tmp"  # marks a file (or folder) being written


def atomic_write(path: str | os.PathLike, write: Callable[[Path], Any]) -> None:
    """Write ``path`` by ``write(tmp)``, where ``tmp`` is a temporary path beside it; on any error
    (Ctrl-C included) the temporary file is removed and ``path`` is left as it was."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}{TMP}{path.suffix}")
    try:
        write(tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """:func:`atomic_write` of a text (UTF-8)."""
    atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
