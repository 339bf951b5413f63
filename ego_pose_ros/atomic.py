"""Writing a file so that readers see the old one or the whole new one, never a part."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

import numpy as np


@contextlib.contextmanager
def replacing(path: str | Path):
    """Yield a temporary file name beside ``path`` (ending in ``.tmp`` and ``path``'s suffix,
    of a name no other process uses) to write; rename it over ``path`` when the block ends,
    or remove it if the block raises. Processes filling the same cache at once (two trainings
    on one data set) never write into each other's file."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".",
                               suffix=".tmp" + path.suffix)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to a temporary file beside ``path`` and rename it over ``path``."""
    with replacing(path) as tmp:
        Path(tmp).write_text(text)


def save_arrays_atomic(path: str | Path, arrays: dict, compressed: bool = False) -> None:
    """``np.savez`` (or ``np.save`` for a ``.npy`` path and one array under key ``""``),
    atomically (:func:`replacing`)."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with replacing(path) as tmp:
        if Path(path).suffix == ".npy":
            np.save(tmp, arrays[""])
        elif compressed:
            np.savez_compressed(tmp, **arrays)
        else:
            np.savez(tmp, **arrays)
