"""Output that is all or nothing: atomic file writes, and output directories that are checked and
locked before any work is done.

- :func:`atomic_write`: a reader sees the old file or the complete new one, never a partial one
  (dataset shards and manifests, checkpoints, training state, reports, figures). A failed write
  (a full disk, a read-only file system) removes its temporary file and raises :class:`OutputError`,
  one line naming the path and the reason ("No space left on device").
- :func:`output_directory`: the directory a command writes into, created and probed for
  writability before the work (so a read-only --out fails in a second, not after an hour), and
  held under an exclusive OS lock (``flock``) for as long as the command runs, so a second writer
  is refused instead of corrupting the first one's files. The kernel drops the lock when its
  process ends, however it ends, so a crash or a reboot never leaves a false lock behind.
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from tradespace.errors import TradespaceError

LOCK_NAME = ".tradespace.lock"


class OutputError(TradespaceError):
    """An output file or directory that cannot be written (one line: path and reason)."""


def os_reason(exc: OSError) -> str:
    """The OS's own words for a failed file operation ('No space left on device')."""
    return exc.strerror or (errno.errorcode.get(exc.errno, "") if exc.errno else "") or str(exc)


def atomic_write(path: Path | str, write: Callable[[str], None]) -> None:
    """Create ``path`` by calling ``write(temporary_path)``, then fsync, chmod 0644 and rename it.

    The temporary file lives beside the target (same filesystem, so the rename is atomic) and is
    removed if ``write`` fails or the process is interrupted. An OSError (full disk, read-only
    file system, a directory that vanished) becomes :class:`OutputError`.
    """
    path = Path(path)
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        os.close(fd)
        write(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except OSError as exc:
        _discard(tmp)
        raise OutputError(f"{path}: cannot write ({os_reason(exc)}); nothing was changed") from None
    except BaseException:
        _discard(tmp)
        raise


def _discard(tmp: str | None) -> None:
    if tmp is not None:
        try:
            Path(tmp).unlink(missing_ok=True)
        except OSError:
            pass


def file_sha256(path: Path | str) -> str:
    """SHA-256 (hex) of a file's bytes: how shards and checkpoints prove they are what was written."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def atomic_write_bytes(path: Path | str, data: bytes) -> None:
    atomic_write(path, lambda tmp: Path(tmp).write_bytes(data))


def atomic_write_text(path: Path | str, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


@contextmanager
def output_directory(path: Path | str, what: str = "--out") -> Iterator[Path]:
    """The directory ``path``, created, checked writable and exclusively locked while the block runs.

    Raises :class:`OutputError` (one line naming ``what`` and the path) if it cannot be created or
    written, or if another process holds it.
    """
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{what} {out}: cannot create the directory ({os_reason(exc)})") from None
    try:
        fd = os.open(out / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise OutputError(f"{what} {out}: not writable ({os_reason(exc)})") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
            raise OutputError(
                f"{what} {out}: in use by another tradespace process"
                + (f" (pid {holder})" if holder.isdigit() else "")
                + "; wait for it to finish or choose another directory"
            ) from None
        try:  # the probe: a lock file can exist in a directory that is no longer writable
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
            probe, name = tempfile.mkstemp(dir=out, prefix=".probe.", suffix=".tmp")
            os.close(probe)
            os.unlink(name)
        except OSError as exc:
            raise OutputError(f"{what} {out}: not writable ({os_reason(exc)})") from None
        yield out
    finally:
        os.close(fd)  # releases the lock
