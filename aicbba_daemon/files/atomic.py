"""Output files written whole or not at all: a temporary file in the target's folder, then a rename.

The CLI's results, scenarios, datasets, weights, CSV, JSON and PNG files go through
:func:`atomic_path`. The temporary file is named ``.aicbba-tmp-<pid>-<host>-<random>-<name>`` so
that a run killed with SIGKILL leaves something recognisable: the next run writing into that
folder removes the temporaries whose process is gone (``<host>`` tags this machine, so a folder
shared between machines or containers never loses another machine's file in progress). The
final file gets the mode an ordinary ``open()`` would give it (``0666`` minus the umask), not
``mkstemp``'s ``0600``. A target that is a symbolic link is written through: the file it points
to is replaced (the link stays); a target that exists and is not a regular file (a character
device such as ``/dev/stdout``, a FIFO, a socket) is opened and written directly, never replaced.
Standard library only.
"""

from __future__ import annotations

import hashlib
import os
import signal
import socket
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

#: Prefix of every temporary output file (how the next run recognises a killed run's leftovers).
TMP_PREFIX = ".aicbba-tmp-"


def current_umask() -> int:
    """The process umask, read without changing it where ``/proc`` allows."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)  # no /proc: read it the classic way (set and restore)
    os.umask(mask)
    return mask


def _host_tag() -> str:
    """Eight hex digits naming this machine (its host name), for temporaries in shared folders."""
    return hashlib.sha256(socket.gethostname().encode()).hexdigest()[:8]


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_stale(folder: Path | str) -> list[Path]:
    """Remove the temporaries in ``folder`` left by runs that no longer exist; return them."""
    removed: list[Path] = []
    try:
        entries = list(Path(folder).iterdir())
    except OSError:
        return removed
    for p in entries:
        if not p.name.startswith(TMP_PREFIX):
            continue
        pid_text, _, rest = p.name[len(TMP_PREFIX) :].partition("-")
        if not rest.startswith(_host_tag() + "-") or not pid_text.isdigit():
            continue
        if int(pid_text) == os.getpid() or _pid_alive(int(pid_text)):
            continue
        try:
            p.unlink()
            removed.append(p)
        except OSError:
            pass
    return removed


def check_target(path: Path | str) -> Path:
    """Raise ``ValueError`` (one line) when ``path`` cannot be an output file: a directory, its
    folder missing or not a folder, or not writable (a read-only file system, say: the folder
    for a file replaced by a rename, the target itself for a device or a FIFO). Return it as a
    ``Path``."""
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{p} is a directory (expected a file name)")
    parent = p.parent
    if not parent.exists():
        raise ValueError(f"directory {parent} does not exist")
    if not parent.is_dir():
        raise ValueError(f"{parent} is not a directory")
    direct = p.exists() and not p.is_file()
    where = p if direct else (p.resolve() if p.is_symlink() else p).parent
    if not os.access(where, os.W_OK if direct else os.W_OK | os.X_OK):
        raise ValueError(f"cannot write {'to' if direct else 'in'} {where} (read-only or not permitted)")
    return p


@contextmanager
def _sigterm_as_exit() -> Iterator[None]:
    """While a temporary exists, SIGTERM unwinds (so the temporary is removed) instead of killing."""
    main = threading.current_thread() is threading.main_thread()
    if not main or signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        yield
        return

    def _exit(signum: int, frame: object) -> None:
        raise SystemExit(128 + signum)

    signal.signal(signal.SIGTERM, _exit)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


@contextmanager
def atomic_path(path: Path | str) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; when the block ends normally, rename it onto ``path``
    (onto a symbolic link's target; ``path`` itself when it is a device or a FIFO).

    On any exception (``KeyboardInterrupt`` and SIGTERM included) the temporary is removed and
    ``path`` is left as it was. Raises ``ValueError`` before anything is written when ``path`` is a
    directory or its folder is missing. Cleans the folder's stale temporaries first.
    """
    p = check_target(path)
    if p.exists() and not p.is_file():  # a device, a FIFO (or a link to one): written directly
        yield p
        return
    if p.is_symlink():
        p = check_target(p.resolve())  # write through the link: its target is the output file
    folder = p.parent
    clean_stale(folder)
    fd, tmp_name = tempfile.mkstemp(
        dir=folder, prefix=f"{TMP_PREFIX}{os.getpid()}-{_host_tag()}-", suffix=f"-{p.name[-100:]}"
    )
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        with _sigterm_as_exit():
            yield tmp
            os.chmod(tmp, 0o666 & ~current_umask())
            os.replace(tmp, p)
    finally:
        tmp.unlink(missing_ok=True)


def write_text(path: Path | str, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; return the path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)
