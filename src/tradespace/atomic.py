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

User data is never touched through a link: the lock file is opened with ``O_NOFOLLOW`` (a symbolic
or hard link planted at its name is refused, its target untouched); a temporary file is created
with ``O_CREAT | O_EXCL | O_NOFOLLOW`` and renamed over the target, and a rename replaces a
symbolic link at the target instead of writing through it. Temporary files are named
``.<target>.<host>-<pid>.<random>.tmp``; the first write of a process into a directory removes
those of this host whose process is dead (a ``kill -9`` leaves one), never a live one's, and never
a file of another name. :func:`remove_own` deletes a file only if :func:`record_own` recorded it
and it is unchanged since.
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import os
import re
import secrets
import socket
import stat
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from tradespace.errors import TradespaceError

LOCK_NAME = ".tradespace.lock"
OWN_NAME = ".tradespace-files.json"  # the files a command wrote into a directory (record_own)
# this host's tag in temporary names: a pid is only judged dead on the host that owns it
HOST_TAG = hashlib.sha256(socket.gethostname().encode()).hexdigest()[:8]
TEMP_PATTERN = re.compile(r"^\..+\.(?P<host>[0-9a-f]{8})-(?P<pid>[0-9]+)\.[0-9a-z]+\.tmp$")
_REAPED: set[str] = set()  # directories whose dead temporary files this process has removed


class OutputError(TradespaceError):
    """An output file or directory that cannot be written (one line: path and reason)."""


def os_reason(exc: OSError) -> str:
    """The OS's own words for a failed file operation ('No space left on device')."""
    return exc.strerror or (errno.errorcode.get(exc.errno, "") if exc.errno else "") or str(exc)


def atomic_write(path: Path | str, write: Callable[[str], None]) -> None:
    """Create ``path`` by calling ``write(temporary_path)``, then fsync, chmod 0644 and rename it.

    The temporary file lives beside the target (same filesystem, so the rename is atomic), is
    created exclusively without following links, and is removed if ``write`` fails or the process
    is interrupted. A symbolic link at ``path`` is replaced, never followed. An OSError (full
    disk, read-only file system, a directory that vanished) becomes :class:`OutputError`.
    """
    path = Path(path)
    reap_stale_temporaries(path.parent)
    fd = tmp = None
    try:
        fd, tmp = _create_temporary(path.parent, path.name)
        write(tmp)
        try:
            now = os.stat(tmp, follow_symlinks=False)
        except FileNotFoundError:
            now = None
        made = os.fstat(fd)
        if now is None or (now.st_dev, now.st_ino) != (made.st_dev, made.st_ino):
            raise OutputError(
                f"{path}: its temporary file was replaced while it was written; nothing was changed"
            )
        os.fsync(fd)
        os.fchmod(fd, 0o644)
        os.replace(tmp, path)
        tmp = None
    except OSError as exc:
        _discard(tmp)
        raise OutputError(f"{path}: cannot write ({os_reason(exc)}); nothing was changed") from None
    except BaseException:
        _discard(tmp)
        raise
    finally:
        if fd is not None:
            os.close(fd)


def _discard(tmp: str | None) -> None:
    """Remove the temporary name (a link there is removed itself, its target untouched)."""
    if tmp is not None:
        try:
            os.unlink(tmp)
        except OSError:
            pass


def _create_temporary(directory: Path, name: str) -> tuple[int, str]:
    """A new, empty temporary file for ``name`` in ``directory``: (fd, path), created with
    ``O_CREAT | O_EXCL | O_NOFOLLOW`` (never an existing file, never through a link)."""
    flags = os.O_RDWR | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC
    for _ in range(100):
        tmp = os.path.join(
            directory, f".{name[:200]}.{HOST_TAG}-{os.getpid()}.{secrets.token_hex(4)}.tmp"
        )
        try:
            return os.open(tmp, flags, 0o600), tmp
        except FileExistsError:
            continue
    raise FileExistsError(errno.EEXIST, "no free temporary file name", str(directory))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):  # another user's process (or not a pid): not ours
        return True
    return True


def reap_stale_temporaries(directory: Path | str) -> list[str]:
    """Remove the temporary files of :func:`atomic_write` in ``directory`` that a dead process of
    this host left (a ``kill -9`` mid-write); once per process and directory. Only plain files
    of the temporary pattern, owned by this user, whose pid has no process: never a live
    process's file, never a link. Returns the names removed."""
    key = os.path.abspath(directory)
    if key in _REAPED:
        return []
    _REAPED.add(key)
    removed = []
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return removed
    for entry in entries:
        m = TEMP_PATTERN.match(entry.name)
        if m is None or m["host"] != HOST_TAG:
            continue
        pid = int(m["pid"])
        if pid == os.getpid() or _alive(pid):
            continue
        try:
            st = entry.stat(follow_symlinks=False)
            if stat.S_ISREG(st.st_mode) and st.st_uid == os.getuid():
                os.unlink(entry.path)
                removed.append(entry.name)
        except OSError:
            pass
    return removed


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


# ----- the files a command wrote: only those are ever deleted ------------------------------------


def _own_record(directory: Path) -> dict:
    try:
        with open(os.path.join(directory, OWN_NAME), "rb", opener=_nofollow) as fh:
            record = json.loads(fh.read())
        files = record.get("files") if isinstance(record, dict) else None
        return {str(k): str(v) for k, v in files.items()} if isinstance(files, dict) else {}
    except (OSError, ValueError):
        return {}


def _nofollow(path, flags):
    return os.open(path, flags | os.O_NOFOLLOW)


def _plain_sha256(path: Path) -> str | None:
    """SHA-256 of a plain file at ``path`` (not through a link), or None."""
    try:
        with open(path, "rb", opener=_nofollow) as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
                return None
            h = hashlib.sha256()
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
            return h.hexdigest()
    except OSError:
        return None


def record_own(path: Path | str) -> None:
    """Record the file at ``path`` (just written) as this project's, with its SHA-256, in its
    directory's ``.tradespace-files.json``: what :func:`remove_own` may delete later."""
    path = Path(path)
    files = _own_record(path.parent)
    digest = _plain_sha256(path)
    if digest is None:
        files.pop(path.name, None)
    else:
        files[path.name] = digest
    atomic_write_text(
        path.parent / OWN_NAME,
        json.dumps({"format": "tradespace-files", "files": files}, indent=1, sort_keys=True),
    )


def remove_own(path: Path | str) -> bool:
    """Delete ``path`` only if :func:`record_own` recorded it and its bytes are the ones recorded
    (a file the user put there, or changed since, is left as it is). Returns whether it is gone
    (True also when there was nothing)."""
    path = Path(path)
    if not os.path.lexists(path):
        return True
    files = _own_record(path.parent)
    digest = files.get(path.name)
    if digest is None or _plain_sha256(path) != digest:
        return False
    try:
        os.unlink(path)
    except OSError as exc:
        raise OutputError(f"{path}: cannot remove ({os_reason(exc)})") from None
    del files[path.name]
    atomic_write_text(
        path.parent / OWN_NAME,
        json.dumps({"format": "tradespace-files", "files": files}, indent=1, sort_keys=True),
    )
    return True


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
    lock = out / LOCK_NAME
    try:
        fd = os.open(
            lock, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, 0o644
        )
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise OutputError(
                f"{what} {out}: {LOCK_NAME} is a symbolic link, not tradespace's lock file; "
                "remove it or choose another directory (its target was not touched)"
            ) from None
        raise OutputError(f"{what} {out}: not writable ({os_reason(exc)})") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode) or st.st_nlink != 1:
        os.close(fd)
        raise OutputError(
            f"{what} {out}: {LOCK_NAME} is not a plain file of its own "
            f"({'a hard link' if stat.S_ISREG(st.st_mode) else 'not a regular file'}); "
            "remove it or choose another directory (it was not changed)"
        )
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
            probe, name = _create_temporary(out, "probe")
            os.close(probe)
            os.unlink(name)
        except OSError as exc:
            raise OutputError(f"{what} {out}: not writable ({os_reason(exc)})") from None
        reap_stale_temporaries(out)  # ours alone now: what a killed run left is removed
        yield out
    finally:
        os.close(fd)  # releases the lock
