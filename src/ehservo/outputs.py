"""Checked output directories and all-or-nothing writing of groups of result files.

Two promises to users: a bad ``--out`` is reported in one line *before* a simulation
spends minutes computing results that cannot be stored, and every file ehservo writes is
complete or absent, never half-written, whatever happens meanwhile (a full disk, Ctrl-C,
``SystemExit``, a SIGKILL).

Files are written to hidden temporary files in the target directory, named
``.<name>.ehservo-<host>-<pid>-<random>.tmp``, flushed to disk and only then renamed over
their targets with :func:`os.replace` (atomic within one file system). The host tag and
process id in the name let a later run recognise and delete leftovers of a killed run
without touching the temporary files of a run that is still writing into the same
directory, even from another machine or container sharing it.
"""

from __future__ import annotations

import contextlib
import errno
import fnmatch
import hashlib
import os
import re
import socket
import stat
import tempfile
import threading
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

from ehservo.config.files import StrPath, file_kind, os_reason, show_path
from ehservo.errors import ConfigError

__all__ = [
    "STALE_TEMP_AGE_S",
    "TEMP_MARKER",
    "TEMP_SUFFIX",
    "atomic_write_bytes",
    "check_output_dir",
    "cleanup_temp_files",
    "current_umask",
    "remove_stale",
    "write_files_atomically",
]

#: Marker and suffix of this module's temporary files. Only names of exactly this form
#: (see :data:`_TEMP_RE`) are ever cleaned up, so other programs' ``*.tmp`` files are safe.
TEMP_MARKER = ".ehservo-"
TEMP_SUFFIX = ".tmp"

#: Age after which a temporary file of this module is removed even when the process that
#: wrote it seems alive (its id may have been reused, or it ran in another PID namespace or
#: on another host). A live writer updates its temporary files within seconds; a whole
#: group of the largest outputs is written in well under a minute, so an hour is safe.
STALE_TEMP_AGE_S = 3600.0

#: Most bytes of the target name copied into a temporary file's name: enough to recognise
#: it, few enough that the temporary name (at most about 40 bytes more) stays within the
#: 255-byte name limit of common file systems however long the target name is.
_TEMP_NAME_BYTES = 64

_PROBE_NAME = "write-probe"

#: Kernel pseudo file systems: they hold no data, creating files there fails late or oddly,
#: and for root writing there can change kernel settings (/proc/sys, /sys).
_VIRTUAL_FS_ROOTS = (Path("/proc"), Path("/sys"))

#: Fallbacks when :func:`os.pathconf` cannot tell the limits (Linux's NAME_MAX and PATH_MAX).
_DEFAULT_NAME_MAX = 255
_DEFAULT_PATH_MAX = 4096

#: Permission bits of a new file before the umask is applied, as ``open(..., "w")`` uses.
_NEW_FILE_MODE = 0o666

#: Restrictive umask set for the instant the umask is read by the fallback method: a file
#: another thread creates in that instant gets owner-only permissions, never wider ones.
_PROBE_UMASK = 0o077

_PROC_STATUS = "/proc/self/status"
_UMASK_LINE_RE = re.compile(r"^Umask:\s*([0-7]+)\s*$", re.MULTILINE)

#: Hex digits of the host tag: a hash of the host name, so that the tag has a fixed,
#: parseable form whatever characters the host name contains.
_HOST_TAG_CHARS = 8

_TEMP_RE = re.compile(
    rf"^\..*\.ehservo-(?P<host>[0-9a-f]{{{_HOST_TAG_CHARS}}})-(?P<pid>\d+)-[A-Za-z0-9_]+\.tmp$", re.DOTALL
)

_UMASK_LOCK = threading.Lock()


# -- helpers ---------------------------------------------------------------------------------


def _pathconf(path: StrPath, name: str, default: int) -> int:
    """``os.pathconf(path, name)``, or ``default`` where the platform cannot tell."""
    try:
        value = os.pathconf(path, name)
    except (OSError, ValueError, AttributeError):
        return default
    return value if value > 0 else default


def current_umask() -> int:
    """The process umask, read without leaving a window in which it is wrong.

    Linux reports the umask in ``/proc/self/status``, which reads it without changing
    it. Elsewhere the only way is to set a new umask and restore the old one; that is
    done under a module lock (so concurrent callers cannot restore each other's
    temporary value) and with a restrictive temporary value (so a file another thread
    creates in that instant is never more accessible than intended). It is read at every
    call, not once at import, because a program may change its umask at any time.

    Returns
    -------
    int
        The umask, e.g. ``0o022``.
    """
    try:
        with open(_PROC_STATUS, encoding="ascii", errors="replace") as fh:
            match = _UMASK_LINE_RE.search(fh.read())
        if match:
            return int(match.group(1), 8)
    except OSError:
        pass
    with _UMASK_LOCK:
        old = os.umask(_PROBE_UMASK)
        os.umask(old)
    return old


def _host_tag() -> str:
    """Short tag of this host (container), to tell whose process ids a temporary name holds."""
    return hashlib.sha256(socket.gethostname().encode("utf-8", "replace")).hexdigest()[:_HOST_TAG_CHARS]


def _temp_prefix(name: str) -> str:
    short = os.fsencode(name)[:_TEMP_NAME_BYTES].decode("utf-8", errors="ignore")
    return f".{short}{TEMP_MARKER}{_host_tag()}-{os.getpid()}-"


def _writer_alive(host: str, pid: int) -> bool:
    """Whether the process that named a temporary file may still be writing it.

    Only a process of this host (and container: they have their own host names and
    process ids) can be looked up; for others this says True and the age decides.
    """
    if host != _host_tag():
        return True
    if pid <= 0:
        return False
    if os.name != "posix":
        # os.kill(pid, 0) would terminate the process on Windows; rely on the age alone.
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # EPERM: it exists but belongs to another user
        return True
    return True


def _fsync_dir(path: Path) -> None:
    """Make renames in ``path`` durable; best effort (not every platform can open a directory)."""
    flags = os.O_RDONLY | getattr(os, "O_DIRECTORY", 0)
    try:
        fd = os.open(path, flags)
    except OSError:
        return
    try:
        with contextlib.suppress(OSError):
            os.fsync(fd)
    finally:
        os.close(fd)


# -- checking the output directory ----------------------------------------------------------


def _under_virtual_fs(path: Path) -> Path | None:
    for root in _VIRTUAL_FS_ROOTS:
        if path == root or root in path.parents:
            return root
    return None


def _nearest_existing(path: Path, key: str, shown: str) -> tuple[Path, os.stat_result]:
    """The deepest existing ancestor of ``path`` (or ``path`` itself) and its stat."""
    for candidate in (path, *path.parents):
        try:
            return candidate, os.stat(candidate)
        except (FileNotFoundError, NotADirectoryError):
            continue
        except OSError as exc:
            if exc.errno == errno.ENAMETOOLONG:
                continue
            raise ConfigError(key, f"cannot use {shown} as output directory: {os_reason(exc)}") from None
    raise ConfigError(key, f"cannot use {shown} as output directory: no part of it exists")


def _check_name_lengths(path: Path, existing: Path, key: str, shown: str) -> None:
    """Refuse names and paths longer than the file system allows, with the limits."""
    name_max = _pathconf(existing, "PC_NAME_MAX", _DEFAULT_NAME_MAX)
    path_max = _pathconf(existing, "PC_PATH_MAX", _DEFAULT_PATH_MAX)
    longest = max((len(os.fsencode(part)) for part in path.parts), default=0)
    total = len(os.fsencode(str(path)))
    if longest > name_max or total >= path_max:
        raise ConfigError(
            key,
            f"cannot use {shown} as output directory: {os.strerror(errno.ENAMETOOLONG)} "
            f"(longest name {longest} bytes, path {total} bytes; at most {name_max} bytes per name "
            f"and {path_max - 1} per path are allowed here)",
        )


def _probe_write(directory: Path, key: str, shown: str) -> None:
    """Create and remove a temporary file in ``directory``: the only reliable writability test.

    Permission bits do not tell (root ignores them, ACLs and read-only mounts are not in
    them), so the directory is tested the way results will be written.
    """
    try:
        fd, probe = tempfile.mkstemp(prefix=_temp_prefix(_PROBE_NAME), suffix=TEMP_SUFFIX, dir=directory)
    except OSError as exc:
        raise ConfigError(key, f"cannot write into output directory {shown}: {os_reason(exc)}") from None
    try:
        os.close(fd)
    finally:
        with contextlib.suppress(OSError):
            os.unlink(probe)


def check_output_dir(path: StrPath, key: str = "--out") -> Path:
    """Check that results can be written into ``path``, creating it if needed.

    Call this before any simulation, so that a bad output location costs the user one
    line instead of the results of a long run.

    The directory and any missing parents **are created** (like ``mkdir -p``), because
    creating it is the only complete test that it can be created; a temporary file is
    then created in it and removed again, because that is the only reliable test that
    files can be written there (permission bits say nothing about read-only mounts, ACLs
    or root).

    Parameters
    ----------
    path:
        The output directory as the user gave it.
    key:
        The option or configuration key that named it, for messages.

    Returns
    -------
    Path
        ``path`` as a :class:`~pathlib.Path`, now an existing, writable directory.

    Raises
    ------
    ConfigError
        If ``path`` is empty or contains a NUL character; exists and is not a directory
        (a file, ``/dev/null``); lies under a regular file; lies under ``/proc`` or
        ``/sys``; has a name or total length beyond the file system's limits; or the
        directory cannot be created or written into (read-only, permission denied, full).
    """
    raw = os.fsdecode(os.fspath(path))
    if raw == "":
        raise ConfigError(key, "the output directory is empty; give the directory to write results into")
    shown = show_path(raw)
    if "\0" in raw:
        raise ConfigError(key, f"cannot use {shown} as output directory: the path contains a NUL character")
    try:
        # Not os.path.abspath: it folds "x/.." lexically, which the kernel does not when x
        # is missing or a symbolic link, so the checked path could differ from the written one.
        absolute = Path(raw).absolute()
        resolved = Path(os.path.realpath(raw))
    except OSError as exc:  # e.g. the working directory was deleted
        raise ConfigError(key, f"cannot use {shown} as output directory: {os_reason(exc)}") from None
    root = _under_virtual_fs(absolute) or _under_virtual_fs(resolved)
    if root is not None:
        raise ConfigError(
            key, f"cannot use {shown} as output directory: it is under {root}, a kernel file system that holds no files"
        )
    existing, st = _nearest_existing(absolute, key, shown)
    if existing == absolute:
        if not stat.S_ISDIR(st.st_mode):
            raise ConfigError(key, f"{shown} exists and is a {file_kind(st.st_mode)}, not a directory")
    else:
        if not stat.S_ISDIR(st.st_mode):
            raise ConfigError(
                key,
                f"cannot create output directory {shown}: {show_path(existing)} is a {file_kind(st.st_mode)}, "
                "not a directory",
            )
        _check_name_lengths(absolute, existing, key, shown)
        if os.path.islink(absolute):
            raise ConfigError(key, f"{shown} is a symbolic link to a missing directory")
        try:
            absolute.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(key, f"cannot create output directory {shown}: {os_reason(exc)}") from None
    _probe_write(absolute, key, shown)
    return Path(raw)


# -- writing -----------------------------------------------------------------------------------


def cleanup_temp_files(out_dir: StrPath) -> list[str]:
    """Remove temporary files that earlier, interrupted writes left in ``out_dir``.

    A run killed by SIGKILL (or the OOM killer, or a power cut) cannot clean up after
    itself. Only files named like this module's temporary files are considered, and only
    those whose writing process no longer exists or that are older than
    :data:`STALE_TEMP_AGE_S` are removed: a run writing into the same directory at the
    same time, from this or another host sharing the directory, keeps its files. Best
    effort: files that cannot be removed are left.

    Parameters
    ----------
    out_dir:
        The directory to clean; a missing or unreadable one is ignored.

    Returns
    -------
    list of str
        Names of the removed files.
    """
    removed: list[str] = []
    now = time.time()
    try:
        entries = list(os.scandir(out_dir))
    except OSError:
        return removed
    for entry in entries:
        match = _TEMP_RE.match(entry.name)
        if match is None:
            continue
        try:
            st = entry.stat(follow_symlinks=False)
        except OSError:
            continue
        if not stat.S_ISREG(st.st_mode):
            continue
        if _writer_alive(match.group("host"), int(match.group("pid"))) and now - st.st_mtime < STALE_TEMP_AGE_S:
            continue
        try:
            os.unlink(entry.path)
        except OSError:
            continue
        removed.append(entry.name)
    return removed


def _check_file_name(name: str, key: str) -> None:
    """Refuse names that are not plain file names in the output directory."""
    if not isinstance(name, str):
        raise TypeError(f"output file names must be str, got {type(name).__name__}")
    bad = (
        name in ("", ".", "..")
        or "/" in name
        or "\0" in name
        or (os.sep in name)
        or (os.altsep is not None and os.altsep in name)
        or _TEMP_RE.match(name) is not None
    )
    if bad:
        raise ConfigError(
            key, f"invalid output file name {show_path(name)}: it must be a plain file name, without directories"
        )


def _as_bytes(name: str, content: str | bytes) -> bytes:
    if isinstance(content, str):
        return content.encode("utf-8")
    if isinstance(content, bytes | bytearray | memoryview):
        return bytes(content)
    raise TypeError(f"content of {name!r} must be str or bytes, got {type(content).__name__}")


def _write_temp(out_dir: Path, name: str, data: bytes, mode: int, temps: list[Path]) -> Path:
    """Write ``data`` to a new temporary file in ``out_dir``, flushed to disk.

    The temporary file is appended to ``temps`` as soon as it exists, so that the
    caller's cleanup sees it whatever is raised afterwards. (An interrupt in the instant
    between its creation and the append leaves it behind; :func:`cleanup_temp_files`
    removes it on a later run, as it does the leftovers of a killed process.)
    """
    fd, tmp_name = tempfile.mkstemp(prefix=_temp_prefix(name), suffix=TEMP_SUFFIX, dir=out_dir)
    tmp = Path(tmp_name)
    temps.append(tmp)
    try:
        if hasattr(os, "fchmod"):
            os.fchmod(fd, mode)  # mkstemp creates 0600; results are shared like any new file
        view = memoryview(data)
        while view:
            written = os.write(fd, view)
            view = view[written:]
        os.fsync(fd)
    finally:
        os.close(fd)
    return tmp


def _check_targets(out_dir: Path, names: Iterable[str], key: str) -> None:
    """Refuse, before anything is written, targets that no rename could replace."""
    name_max = _pathconf(out_dir, "PC_NAME_MAX", _DEFAULT_NAME_MAX)
    for name in names:
        target = out_dir / name
        if len(os.fsencode(name)) > name_max:
            raise ConfigError(
                key,
                f"cannot write {show_path(target)}: {os.strerror(errno.ENAMETOOLONG)} "
                f"(at most {name_max} bytes per name are allowed here)",
            )
        try:
            is_dir = stat.S_ISDIR(os.stat(target).st_mode)
        except FileNotFoundError:
            continue
        except OSError as exc:
            raise ConfigError(key, f"cannot write {show_path(target)}: {os_reason(exc)}") from None
        if is_dir:
            raise ConfigError(key, f"cannot write {show_path(target)}: it is a directory")


def write_files_atomically(
    out_dir: StrPath,
    files: Mapping[str, str | bytes],
    *,
    key: str = "--out",
    stale_patterns: Sequence[str] = (),
) -> None:
    """Write several files into ``out_dir`` so that each is complete or absent.

    Every file is first written to a hidden temporary file in ``out_dir`` (so that the
    rename stays within one file system), flushed to disk with ``fsync``, and only when
    *all* of them are written are they renamed over their targets with :func:`os.replace`.
    If anything fails or interrupts the writing — a full disk, ``KeyboardInterrupt`` from
    Ctrl-C or a signal handler, ``SystemExit`` — every temporary file is removed and no
    target is touched: the previous results stay as they were. The renames themselves only
    fail in exotic circumstances (checked beforehand where possible: a target that is a
    directory, a name that is too long); should one fail, the files renamed before it are
    already the new ones.

    New files get the permissions of any newly created file, ``0o666`` masked by the
    process umask (read at call time), not the ``0o600`` of :func:`tempfile.mkstemp`.
    Text is encoded as UTF-8 and written without newline translation.

    ``out_dir`` is created if missing, and leftovers of earlier, killed runs are removed
    first (see :func:`cleanup_temp_files`).

    Parameters
    ----------
    out_dir:
        Target directory; see :func:`check_output_dir` for checking it early.
    files:
        File name (without directories) to content; ``str`` is written as UTF-8.
    key:
        The option that named ``out_dir``, for messages.
    stale_patterns:
        Glob patterns of earlier outputs to remove *after* the new group is in place when
        they are not part of it (e.g. ``("plot_*.png",)``); see :func:`remove_stale`.

    Raises
    ------
    ConfigError
        If a name is not a plain file name, or a file cannot be written (the message
        names the file and the operating system's reason, e.g. "No space left on device").
    BaseException
        ``KeyboardInterrupt``, ``SystemExit`` and other exceptions are re-raised unchanged
        after the temporary files are removed.
    """
    out = Path(out_dir)
    items = [(name, _as_bytes(name, content)) for name, content in files.items()]
    for name, _ in items:
        _check_file_name(name, key)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(key, f"cannot create output directory {show_path(out)}: {os_reason(exc)}") from None
    cleanup_temp_files(out)
    _check_targets(out, (name for name, _ in items), key)
    mode = _NEW_FILE_MODE & ~current_umask()
    temps: list[Path] = []  # created and not yet renamed; removed in `finally`
    try:
        staged: list[tuple[Path, Path]] = []
        for name, data in items:
            target = out / name
            try:
                staged.append((_write_temp(out, name, data, mode, temps), target))
            except OSError as exc:
                raise ConfigError(key, f"cannot write {show_path(target)}: {os_reason(exc)}") from None
        for tmp, target in staged:
            try:
                os.replace(tmp, target)
            except OSError as exc:
                raise ConfigError(key, f"cannot write {show_path(target)}: {os_reason(exc)}") from None
            temps.remove(tmp)
        _fsync_dir(out)
    finally:
        # try/finally, not `except Exception`: KeyboardInterrupt and SystemExit must clean up too.
        for tmp in temps:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
    if stale_patterns:
        remove_stale(out, {name for name, _ in items}, stale_patterns, key=key)


def atomic_write_bytes(path: StrPath, data: bytes, *, key: str = "--out") -> None:
    """Write one file so that it is complete or absent; see :func:`write_files_atomically`.

    Parameters
    ----------
    path:
        The file to write; its directory is created if missing.
    data:
        The content.
    key:
        The option that named the location, for messages.
    """
    target = Path(path)
    write_files_atomically(target.parent, {target.name: data}, key=key)


def _check_pattern(pattern: str, key: str) -> None:
    if not pattern or "/" in pattern or os.sep in pattern or (os.altsep is not None and os.altsep in pattern):
        raise ConfigError(key, f"invalid stale-file pattern {pattern!r}: it must be a file-name pattern like '*.png'")


def remove_stale(out_dir: StrPath, keep: set[str], patterns: Sequence[str], *, key: str = "--out") -> list[str]:
    """Delete earlier outputs in ``out_dir`` that match ``patterns`` but are not in ``keep``.

    When a study is re-run with, say, fewer plots, the old plots would otherwise linger
    next to the new results and be mistaken for them. Call it *after* the new group is
    written (as :func:`write_files_atomically` does with ``stale_patterns``), so that an
    interrupted run never leaves the directory with neither old nor new results.

    Only regular files and symbolic links directly in ``out_dir`` are removed (a link,
    not its target); directories and this module's temporary files never are.

    Parameters
    ----------
    out_dir:
        The output directory.
    keep:
        Names that belong to the current results.
    patterns:
        :mod:`fnmatch` patterns of file names (no directories), e.g. ``("plot_*.png",)``.
    key:
        The option that named ``out_dir``, for messages.

    Returns
    -------
    list of str
        Names of the removed files, sorted.

    Raises
    ------
    ConfigError
        If a pattern names directories, or a matching file cannot be removed.
    """
    for pattern in patterns:
        _check_pattern(pattern, key)
    try:
        entries = list(os.scandir(out_dir))
    except FileNotFoundError:
        return []
    except OSError as exc:
        raise ConfigError(key, f"cannot list output directory {show_path(out_dir)}: {os_reason(exc)}") from None
    removed: list[str] = []
    for entry in sorted(entries, key=lambda e: e.name):
        name = entry.name
        if name in keep or _TEMP_RE.match(name) or not any(fnmatch.fnmatchcase(name, p) for p in patterns):
            continue
        try:
            if entry.is_dir(follow_symlinks=False):
                continue
            os.unlink(entry.path)
        except FileNotFoundError:
            continue
        except OSError as exc:
            raise ConfigError(key, f"cannot remove old output {show_path(entry.path)}: {os_reason(exc)}") from None
        removed.append(name)
    return removed
