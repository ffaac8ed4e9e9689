"""Atomic writes: a reader of the target sees the previous version or the new one, whole.

Every write goes to its own temporary file beside the target (a unique name from mkstemp, so
two writers of one target never share, and so never delete or rename, each other's temp file),
is fsynced, then renamed over the target with os.replace. A write that fails removes its temp
file. The rename itself is not fsynced: after a power cut the target may still be the previous
version, which is whole, as a checkpoint one step older is.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

# mkstemp creates files 0600; the targets should get the mode open() would give them. The
# umask can only be read by setting it, so it is read once, at import, before any threads.
_UMASK = os.umask(0)
os.umask(_UMASK)


@contextmanager
def atomic_file(path: str | Path) -> Iterator[BinaryIO]:
    """A binary file to write `path`'s new content into (np.savez, torch.save and fh.write all
    take one); it replaces `path` when the block ends without an exception."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            os.fchmod(fh.fileno(), 0o666 & ~_UMASK)
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(name, path)
    except BaseException:
        Path(name).unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    with atomic_file(path) as fh:
        fh.write(data)


def atomic_write_text(path: str | Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


@contextmanager
def atomic_directory(path: str | Path) -> Iterator[Path]:
    """A fresh temporary directory to fill; it replaces the directory `path` (removed first if
    present) when the block ends without an exception, its files fsynced first. A process
    killed inside the block leaves a `.{name}.*.tmp` directory beside `path`, never a partial
    `path`. Removing, then renaming, is two steps: one writer of `path` at a time (collections
    hold their stage lock)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp"))
    try:
        tmp.chmod(0o777 & ~_UMASK)
        yield tmp
        for file in (f for f in tmp.iterdir() if f.is_file()):
            with open(file, "rb") as fh:
                os.fsync(fh.fileno())
        # os.replace cannot rename a directory over a non-empty one.
        if path.exists():
            shutil.rmtree(path)
        os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
