"""Output paths: checked before any computing, and written all or nothing.

A study that runs for minutes and then cannot write its result has wasted the minutes, so the
commands check their output path first (`output_dir`, `output_file`). A set of files that
belong together (a figure, its table, the scenario) is written to temporary names in the
target folder and renamed only when every file was written (`write_all`): a failure leaves
the folder as it was.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from ._core import InputError

__all__ = ["output_dir", "output_file", "write_all"]


def _path(path: Any, name: str) -> Path:
    if path is None or not str(path):
        # Path("") is the current directory: an empty --out wrote there silently.
        raise InputError(f"{name} must be a non-empty path, got {path!r}")
    return Path(path)


def _writable_folder(folder: Path, path: Path, name: str) -> None:
    if not folder.is_dir():
        raise InputError(f"{name} = {str(path)!r}: the folder {str(folder)!r} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(f"{name} = {str(path)!r}: the folder {str(folder)!r} is not writable")


def output_dir(path: Any, name: str = "out") -> Path:
    """`path` as an output directory: an existing writable directory, or one that can be made
    (its nearest existing ancestor is a writable directory)."""
    p = _path(path, name)
    if p.exists() and not p.is_dir():
        raise InputError(f"{name} = {str(p)!r} exists and is not a directory")
    folder = p
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    _writable_folder(folder, p, name)
    return p


def output_file(path: Any, name: str = "out") -> Path:
    """`path` as an output file: not a directory, in an existing writable folder."""
    p = _path(path, name)
    if p.is_dir():
        raise InputError(f"{name} = {str(p)!r} is a directory, not a file")
    _writable_folder(p.parent, p, name)
    return p


def write_all(files: Mapping[Path, Callable[[Path], object]]) -> None:
    """Writes each file with its writer (called with a temporary path beside the file, of
    the same suffix so that formats chosen by extension still work), then renames all of
    them; when a writer fails, removes the temporaries and re-raises. Folders are made."""
    tmps: list[tuple[Path, Path]] = []
    try:
        for final, write in files.items():
            final.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(
                dir=final.parent, prefix=f".{final.stem}.", suffix=final.suffix
            )
            os.close(fd)
            tmps.append((Path(tmp), final))
            write(Path(tmp))
        for tmp, final in tmps:
            os.replace(tmp, final)
    except BaseException:
        for tmp, _ in tmps:
            tmp.unlink(missing_ok=True)
        raise
