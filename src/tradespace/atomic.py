"""Atomic file writes: a reader sees the old file or the complete new one, never a partial one.

Used for everything that must survive being killed mid-write (dataset shards and manifests,
checkpoints, training state).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Callable


def atomic_write(path: Path | str, write: Callable[[str], None]) -> None:
    """Create ``path`` by calling ``write(temporary_path)``, then fsync, chmod 0644 and rename it.

    The temporary file lives beside the target (same filesystem, so the rename is atomic) and is
    removed if ``write`` fails or the process is interrupted.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: Path | str, data: bytes) -> None:
    atomic_write(path, lambda tmp: Path(tmp).write_bytes(data))
