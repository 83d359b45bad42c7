"""Checks of the CLI's output paths, so a missing or read-only directory is reported as
what it is (a readable DataFileError naming the path and the flag), never a traceback."""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import DataFileError, GliderAdcpNavError


def output_directory(path, flag: str) -> Path:
    """The directory given to `flag`, created if absent; raises DataFileError when it
    is a file, cannot be created or is not writable."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise DataFileError(path, f"{flag}: exists and is not a directory")
    if not path.exists():
        try:
            path.mkdir(parents=True)
        except OSError as exc:
            raise DataFileError(path, f"{flag}: cannot create the directory "
                                      f"({exc.strerror or exc})") from exc
    if not os.access(path, os.W_OK | os.X_OK):
        raise DataFileError(path, f"{flag}: the directory is not writable (read-only?)")
    return path


def output_file(path, flag: str, overwrite: bool) -> Path:
    """A file to write for `flag`: its directory must exist and be writable, and an
    existing file is replaced only with `overwrite`."""
    path = Path(path)
    parent = path.parent
    if not parent.is_dir():
        raise DataFileError(path, f"{flag}: the directory {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise DataFileError(path, f"{flag}: the directory {parent} is not writable "
                                  "(read-only?)")
    if path.is_dir():
        raise DataFileError(path, f"{flag}: is a directory, expected a file name")
    if path.exists() and not overwrite:
        raise DataFileError(path, f"{flag}: exists (use --overwrite to replace it)")
    return path


def refuse_repeated_inputs(paths) -> None:
    """GliderAdcpNavError (a usage error) for an input given twice (as the same file)."""
    first = {}
    for path in map(Path, paths):
        key = path.resolve()
        if key in first:
            also = "" if str(first[key]) == str(path) else f" (also as {first[key]})"
            raise GliderAdcpNavError(f"{path} is given twice{also}")
        first[key] = path
