"""Atomic, durable replacement of a file: the one way heeltoe writes a file that must never be half-written.

Pure Python, no ROS: the numerical packages import it.

Guarantee of :func:`write_atomically` (POSIX, a local filesystem): the data goes to a
temporary file of its own (``mkstemp``) in the target's folder, is flushed and fsynced,
renamed over the target (``os.replace``, atomic within one folder), and the folder is
fsynced so the rename survives a power loss.  A reader therefore sees the old file or the
new one, never a mixture; concurrent writers never share a temporary file (the last
rename wins); on an error the target is untouched and the temporary file removed (a crash
may leave a ``.<name>.*.tmp`` file beside it, never a damaged target).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path


def fsync_path(path: Path) -> None:
    """fsync a file or a folder (a folder's fsync makes the renames in it durable)."""
    descriptor = os.open(path, os.O_RDONLY)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


def write_atomically(path: Path, data: bytes | str, *, mode: int = 0o644, keep_previous: Path | None = None) -> None:
    """Replace ``path`` by ``data`` (str is written as UTF-8) with the module's guarantee.

    ``mode``: the new file's permission bits.  ``keep_previous``: if given, the file at
    ``path`` (if any) is first renamed there, in the same folder, so the former version
    survives beside the new one (between the two renames ``path`` is briefly absent).
    """
    path = Path(path)
    content = data.encode() if isinstance(data, str) else data
    descriptor, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(descriptor, "wb") as stream:
            stream.write(content)
            stream.flush()
            os.fsync(stream.fileno())
        os.chmod(temporary, mode)
        if keep_previous is not None:
            with contextlib.suppress(FileNotFoundError):  # the first write, or another writer moved it meanwhile
                os.replace(path, keep_previous)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    fsync_path(path.parent)
