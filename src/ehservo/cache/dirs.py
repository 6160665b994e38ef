"""The cache root and its directories: created 0700, checked before anything in them is read.

numba loads its index with :mod:`pickle` and a kernel is imported as Python, so a directory
someone else can write into is code execution as you (see :mod:`ehservo.cache`). Every
directory of the chain, from the root down to the one a file is read from, is checked by
:func:`secure_dir`; a failing one is refused with a one-line :class:`CacheDirError`.
"""

from __future__ import annotations

import contextlib
import functools
import os
import pwd
import stat
import tempfile
from pathlib import Path

from ehservo.errors import EhservoError

#: environment variable naming the cache root (default: the user cache)
CACHE_ENV = "EHSERVO_CACHE_DIR"
#: file-name prefix of generated kernel modules
KERNEL_PREFIX = "ehservo_kernel_"


class CacheDirError(EhservoError):
    """A cache directory is not safe to load compiled code from (or cannot be created)."""


def _owner(uid: int) -> str:
    try:
        return f"{pwd.getpwuid(uid).pw_name} (uid {uid})"
    except KeyError:
        return f"uid {uid}"


def _private_group(st: os.stat_result) -> bool:
    """Whether a directory's group is its owner's private group (a user-private-group system).

    With ``umask 002`` (Debian, Ubuntu) directories come out group-writable, but the group is
    the owner's own: named like the owner, their primary group, no other members. Writable by
    that group is writable by no one else.
    """
    import grp

    try:
        owner = pwd.getpwuid(st.st_uid)
        group = grp.getgrgid(st.st_gid)
    except KeyError:
        return False
    return owner.pw_gid == st.st_gid and group.gr_name == owner.pw_name and not set(group.gr_mem) - {owner.pw_name}


def _writable_by_others(st: os.stat_result) -> str | None:
    if st.st_mode & 0o002:
        return "others"
    if st.st_mode & 0o020 and not _private_group(st):
        return "its group"
    return None


def unsafe_reason(path: Path) -> str | None:
    """Why ``path`` (an existing directory) may not hold code we load, or None if it may."""
    me = os.geteuid()
    try:
        lst = os.lstat(path)
        if stat.S_ISLNK(lst.st_mode) and lst.st_uid != me:
            return f"{path} is a symbolic link owned by {_owner(lst.st_uid)}"
        st = os.stat(path)
    except OSError as exc:
        return f"{path}: {exc.strerror}"
    if not stat.S_ISDIR(st.st_mode):
        return f"{path} is not a directory"
    if st.st_uid != me:
        return f"{path} is owned by {_owner(st.st_uid)}, not by you"
    who = _writable_by_others(st)
    if who:
        return f"{path} is writable by {who} (mode {stat.S_IMODE(st.st_mode):04o})"
    return None


def ancestor_reason(path: Path) -> str | None:
    """Why a parent of the root would let someone else replace the root, or None."""
    me = os.geteuid()
    for parent in path.resolve().parents:
        try:
            st = os.stat(parent)
        except OSError:
            continue
        if st.st_uid not in (0, me):
            return f"its parent {parent} is owned by {_owner(st.st_uid)}"
        if _writable_by_others(st) and not st.st_mode & stat.S_ISVTX:
            mode = stat.S_IMODE(st.st_mode)
            return f"its parent {parent} is writable by group or others without the sticky bit (mode {mode:04o})"
    return None


def refusal(what: str, reason: str) -> CacheDirError:
    """The one-line error refusing a directory (``what`` names it for the reader)."""
    return CacheDirError(
        f"refusing the {what}: {reason}; compiled code is loaded from it, so only you may write it "
        f"(chmod 700 it, remove it, or set {CACHE_ENV} to a directory of your own)"
    )


def _make_chain(top: Path, path: Path, what: str) -> None:
    """Create ``path`` and its missing parents below ``top`` 0700, checking each on the way down."""
    rel = path.relative_to(top)
    current = top
    for part in ("", *rel.parts):
        current = current / part if part else current
        try:
            os.mkdir(current, 0o700)
        except FileExistsError:
            pass
        reason = unsafe_reason(current)
        if reason:
            raise refusal(what, reason)


def secure_dir(path: Path, what: str = "ehservo cache directory") -> Path:
    """``path`` inside the cache root, created 0700 if missing; CacheDirError if it is not yours alone."""
    root = cache_root()
    path = Path(path)
    try:
        path.relative_to(root)
    except ValueError:
        raise CacheDirError(f"{path} is outside the ehservo cache root {root}") from None
    try:
        _make_chain(root, path, what)
    except OSError as exc:
        raise CacheDirError(f"cannot create the {what} {path}: {exc.strerror}") from None
    return path


def _prepare_root(path: Path, what: str) -> None:
    """Create the root 0700 (parents as needed) and check it and its parents; OSError if unwritable."""
    missing = [p for p in (path, *path.parents) if not os.path.lexists(p)]
    for p in reversed(missing):
        os.mkdir(p, 0o700)
    reason = unsafe_reason(path) or ancestor_reason(path)
    if reason:
        raise refusal(what, reason)
    if not os.access(path, os.W_OK | os.X_OK):
        raise PermissionError(13, "not writable", str(path))


def root_candidates() -> list[tuple[Path, str]]:
    """The cache roots in order of preference, with what each is (for messages)."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return [(Path(env).expanduser().absolute(), f"cache directory {CACHE_ENV}={env}")]
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return [
        (Path(base) / "ehservo", "ehservo cache directory"),
        (Path(tempfile.gettempdir()) / f"ehservo-{os.geteuid()}", "fallback ehservo cache directory"),
    ]


@functools.lru_cache(maxsize=8)
def _root_for(candidates: tuple[tuple[Path, str], ...]) -> Path:
    errors = []
    for path, what in candidates:
        try:
            _prepare_root(path, what)
            return path
        except CacheDirError:
            raise  # unsafe: refused, not skipped
        except OSError as exc:  # cannot be created or written (read-only home, ...): try the next
            errors.append(f"{path}: {exc.strerror or exc}")
    raise CacheDirError(f"no writable directory for compiled code ({'; '.join(errors)}); set {CACHE_ENV}")


def cache_root() -> Path:
    """The checked cache root (see the module docstring); CacheDirError if refused."""
    return _root_for(tuple(root_candidates()))


def kernel_dir() -> Path:
    """The checked directory of generated kernel modules."""
    return secure_dir(cache_root() / "kernels", "kernel cache directory")


def numba_dir() -> Path:
    """The checked directory of numba's caches of ehservo-compiled functions."""
    return secure_dir(cache_root() / "numba", "numba cache directory")


def write_once(name: str, text: str) -> Path:
    """``kernels/name.py`` with ``text``, created atomically if absent (never rewritten).

    Rewriting a kernel another process has loaded would invalidate numba's index for it, so
    concurrent writers race with ``os.link`` and the first complete copy wins.
    """
    directory = kernel_dir()
    # Python reads the kernel's .pyc from here when it imports it, before numba looks at anything
    secure_dir(directory / "__pycache__", "kernel cache directory")
    target = directory / f"{name}.py"
    with contextlib.suppress(OSError):
        if target.is_file() and target.read_text(encoding="utf-8") == text:
            return target
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=directory)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(text)
            try:
                os.link(tmp, target)  # fails if another process created it first: keep theirs
            except FileExistsError:
                if target.read_text(encoding="utf-8") != text:  # a damaged leftover: replace it
                    os.replace(tmp, target)
                    tmp = ""
        finally:
            if tmp:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(tmp)
    except OSError as exc:
        raise CacheDirError(f"cannot write the kernel {target}: {exc.strerror or exc}") from None
    return target


def existing_root() -> tuple[Path, str, str | None] | None:
    """(root, what it is, why it is refused or None) of the root in use, without creating anything.

    None when no candidate exists yet (nothing has been compiled).
    """
    for path, what in root_candidates():
        if os.path.lexists(path):
            return path, what, unsafe_reason(path) or ancestor_reason(path)
    return None

