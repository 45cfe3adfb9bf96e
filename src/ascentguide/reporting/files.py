"""Files: atomic writes with the umask's permissions, JSON, and output paths checked before work."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

from ..errors import OutputError


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def replace_atomic(path, write):
    """Call ``write(tmp_path)``, then move the file onto ``path``: readers see the old file or the new one.

    The file gets the permissions the umask gives a new file (``mkstemp`` alone would give 0600).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_atomic(path, text):
    """Write text to ``path`` atomically (see :func:`replace_atomic`)."""
    replace_atomic(path, lambda tmp: Path(tmp).write_text(text))


FIGURE_SUFFIXES = (".png", ".pdf", ".svg")


def check_directory(path, option):
    """Fail now, not after the work, if ``path`` cannot be made a writable directory.

    Checked by doing it: the directory is made and a probe file written in it
    and removed (``os.access`` says yes to root everywhere, and knows nothing
    of read-only mounts).
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{option} {path}: exists and is not a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".ascentguide-probe-"):
            pass
    except OSError as err:
        raise OutputError(f"{option} {path}: cannot write there ({err.strerror or err})") from None


def check_file(path, option, suffixes=None):
    """Fail now if the file ``path`` cannot be written, or has a suffix other than ``suffixes``."""
    path = Path(path)
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise OutputError(f"{option} {path}: the file type must be one of {', '.join(suffixes)}")
    if path.is_dir():
        raise OutputError(f"{option} {path}: is a directory")
    check_directory(path.parent, option)


def output_file(text):
    """An ``argparse`` type for a file to be written: its :class:`~pathlib.Path`, checked now (by
    :func:`check_file`), so that a bad path is one line at the start, not a traceback at the end."""
    import argparse

    try:
        check_file(text, "")
    except OutputError as err:
        raise argparse.ArgumentTypeError(str(err).strip()) from None
    return Path(text)


def plain(value):
    """Plain Python values for JSON; a non-finite number becomes null (JSON has no NaN)."""
    if isinstance(value, (float, np.floating)) and not np.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        if value.dtype.kind == "f":  # vectorised: a flight's histories are thousands of numbers
            return np.where(np.isfinite(value), value, None).tolist()
        return plain(value.tolist())
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    return value


def write_json(path, data, indent=2):
    """Write ``data`` as JSON, atomically: indented for a person, or compact (``indent=None``) for a
    machine's record, which Python's JSON encoder writes in a third of the time."""
    write_atomic(path, json.dumps(plain(data), indent=indent) + "\n")
