"""Output directories written all or nothing, and files that never write through a link.

Every command that writes results (``run``, ``compare``, ``reproduce``,
``sweep``, ``plot``) goes through this module:

- :class:`OutputDir` stages a whole directory beside its target and swaps it
  in at :meth:`OutputDir.commit`, so a reader sees the old contents or the
  new ones, never a mix of two runs and never a partial set. A target that
  already holds files is refused unless the caller asks to replace it.
- :func:`write_file` writes one file atomically inside a directory that is
  filled over time (a sweep's trials): a temporary file, then a rename, with
  no symlink followed anywhere below the output's root.

Files are created with the process's umask (0644 by default). Failures to
write (a full disk, a file-size limit, a read-only directory) are collected
and raised together as :class:`~uvservo.errors.OutputError`, after what could
be written was kept; the CLI exits with ``EXIT_OUTPUT_ERROR`` for it.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import os
import re
import shutil
import tempfile
from pathlib import Path
from typing import Callable

from uvservo.errors import ConfigError, OutputError
from uvservo.exits import EXIT_OUTPUT_ERROR  # the exit code of a command whose results could not all be written

__all__ = ["EXIT_OUTPUT_ERROR", "OutputDir", "write_file", "inside", "clean_stale"]


_STAGING = ".partial"
_OLD = ".replaced"
_STALE = re.compile(r"^\.(?P<name>.+)\.(partial|replaced)-(?P<pid>\d+)-[A-Za-z0-9_]+$")
_TMP = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)\.tmp$")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_stale(directory: str | Path) -> list[Path]:
    """Remove staging directories and temporary files in ``directory`` left by processes that died.

    Only names this module makes are touched, and only when the process that
    made them (its pid is in the name) is gone. Returns what was removed.
    """
    d = Path(directory)
    removed = []
    try:
        entries = list(os.scandir(d))
    except OSError:
        return removed
    for entry in entries:
        m = _STALE.match(entry.name) or _TMP.match(entry.name)
        if m is None or int(m["pid"]) == os.getpid() or _alive(int(m["pid"])):
            continue
        path = Path(entry.path)
        try:
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(path)
            else:
                path.unlink()
            removed.append(path)
        except OSError:
            pass
    return removed


def inside(root: str | Path, relative: str | Path) -> Path:
    """``root / relative``, refusing a path that leaves ``root`` or passes through a symlink below it."""
    root = Path(root)
    rel = Path(relative)
    if rel.is_absolute() or ".." in rel.parts or not rel.parts:
        raise ValueError(f"output path {str(relative)!r} must be a relative path inside {root}")
    path = root
    for part in rel.parts:
        path = path / part
        if path.is_symlink():
            raise OutputError(f"{path} is a symbolic link; uvservo writes no output through a link", [str(path)])
    return path


def write_file(root: str | Path, relative: str | Path, data: bytes | str | Callable) -> Path:
    """Write ``root / relative`` atomically and return its path.

    ``data`` is bytes, text (UTF-8) or a function that writes into a binary
    file. The file appears whole or not at all; a symlink anywhere below
    ``root`` is refused, never followed. Raises OutputError naming the file
    when it cannot be written.
    """
    path = inside(root, relative)
    try:
        _write(path, data)
    except OSError as err:
        raise OutputError(f"cannot write {path}: {_reason(err)}", [str(path)]) from None
    return path


def _write(path: Path, data: bytes | str | Callable) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".{path.name}.{os.getpid()}.tmp"
    flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(tmp, flags, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as f:
            if callable(data):
                data(f)
            else:
                f.write(data.encode() if isinstance(data, str) else data)
        os.replace(tmp, path)  # inside() refused a link at path: the rename puts a new file in place
    except BaseException:
        _unlink_quietly(tmp)
        raise


def _unlink_quietly(path: Path) -> None:
    try:
        path.unlink()
    except OSError:
        pass


def _reason(err: OSError) -> str:
    if err.errno in (errno.ENOSPC, errno.EDQUOT):
        return "the disk is full"
    if err.errno == errno.EFBIG:
        return "the file-size limit was reached"
    if err.errno == errno.ELOOP:
        return "it is a symbolic link, which uvservo does not write through"
    return err.strerror or str(err)


def _check_replaceable(target: Path, what: str) -> None:
    """Refuse to replace a directory no results live in: the root, a home, the working directory or one above it, a repository."""
    real = target.resolve()
    cwd = Path.cwd().resolve()
    protected = {Path(real.anchor), Path.home().resolve()}
    if real in protected or real == cwd or real in cwd.parents or (real / ".git").exists():
        raise ConfigError(
            f"{what} {target}: is not a results directory (the root, a home, the working directory or one above it, "
            "or a repository); replacing it would remove what it holds: give a directory of its own for the results"
        )


def _exchange(a: Path, b: Path) -> bool:
    """Swap two directory entries in one step (Linux renameat2 RENAME_EXCHANGE); False where unsupported."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    AT_FDCWD, RENAME_EXCHANGE = -100, 2
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    return renameat2(AT_FDCWD, os.fsencode(a), AT_FDCWD, os.fsencode(b), RENAME_EXCHANGE) == 0


class OutputDir:
    """A directory of results that replaces ``target`` whole, or not at all.

    Parameters
    ----------
    target : path
        The directory the user named (``--out``).
    overwrite : bool
        Replace a ``target`` that already holds files. Without it such a
        target is refused with a ConfigError before anything runs.
    what : str
        How the CLI names the option, for messages (``--out``).

    Write into it with :meth:`write` (or :meth:`path` for a writer of its
    own, such as an image saver), then :meth:`commit`. Leaving a ``with``
    block by an exception discards the staged files; the target is left as
    it was.
    """

    def __init__(self, target: str | Path, overwrite: bool = False, what: str = "--out"):
        self.target = Path(target)
        self.what = what
        self.failed: list[str] = []
        self.committed = False
        self._check(overwrite)
        clean_stale(self.target.parent)
        try:
            self.staging = Path(tempfile.mkdtemp(dir=self.target.parent, prefix=f".{self.target.name}{_STAGING}-{os.getpid()}-"))
            os.chmod(self.staging, 0o777 & ~_umask())
        except OSError as err:
            raise ConfigError(f"{what} {self.target}: cannot write in {self.target.parent} ({err.strerror or err})") from None

    def _check(self, overwrite: bool) -> None:
        t = self.target
        if t.is_symlink():
            raise ConfigError(f"{self.what} {t}: is a symbolic link; give a real directory (uvservo writes no output through a link)")
        for parent in t.parents:
            if parent.exists() and not parent.is_dir():
                raise ConfigError(f"{self.what} {t}: {parent} is a file, not a directory")
        if t.exists() and not t.is_dir():
            raise ConfigError(f"{self.what} {t}: exists and is not a directory; give a directory for the results")
        try:
            t.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise ConfigError(f"{self.what} {t}: cannot create {t.parent} ({err.strerror or err})") from None
        if not os.access(t.parent, os.W_OK | os.X_OK):
            raise ConfigError(f"{self.what} {t}: {t.parent} is not writable")
        if t.is_dir() and overwrite:
            _check_replaceable(t, self.what)
        if t.is_dir() and not overwrite:
            held = sorted(p.name for p in t.iterdir())
            if held:
                shown = ", ".join(held[:5]) + (", ..." if len(held) > 5 else "")
                raise ConfigError(
                    f"{self.what} {t}: holds files of an earlier run ({shown}); give a new or empty directory, "
                    "or --overwrite to replace its contents"
                )

    def __enter__(self) -> "OutputDir":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if not self.committed:
            self.discard()

    def path(self, relative: str | Path, directory: bool = False) -> Path:
        """Where ``relative`` is staged (its parent created; itself too when ``directory``)."""
        p = inside(self.staging, relative)
        (p if directory else p.parent).mkdir(parents=True, exist_ok=True)
        return p

    def write(self, relative: str | Path, data: bytes | str | Callable) -> bool:
        """Stage one file; False (and the file listed in :attr:`failed`) when it could not be written."""
        try:
            _write(inside(self.staging, relative), data)
        except OSError as err:
            self.failed.append(f"{relative} ({_reason(err)})")
            return False
        return True

    def commit(self) -> Path:
        """Put the staged files in place of the target; raise OutputError if any file failed.

        What could be written is in place even when OutputError is raised.
        """
        t = self.target
        if t.is_dir():
            if not _exchange(self.staging, t):
                old = Path(tempfile.mkdtemp(dir=t.parent, prefix=f".{t.name}{_OLD}-{os.getpid()}-"))
                os.rmdir(old)
                os.rename(t, old)
                os.rename(self.staging, t)
                self.staging = old
            shutil.rmtree(self.staging, ignore_errors=True)  # after the exchange it holds the old contents
        else:
            os.rename(self.staging, t)
        self.committed = True
        if self.failed:
            written = sorted(str(p.relative_to(t)) for p in t.rglob("*") if p.is_file())
            raise OutputError(
                f"could not write {', '.join(self.failed)} in {t}; written: {', '.join(written) or 'nothing'}", self.failed
            )
        return t

    def discard(self) -> None:
        """Remove the staged files; the target is left as it was."""
        shutil.rmtree(self.staging, ignore_errors=True)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask

