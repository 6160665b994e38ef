"""A study's output directory: checked before any run, locked by one study at a time, named safely.

:func:`output_directory` checks (and creates) ``--out`` and, for studies, holds
:class:`StudyLock` (``fcntl.flock`` on ``OUT/.ehservo.lock``, naming the holder's pid) for
the whole study, so two studies never write one directory; :func:`directory_names` gives
scenarios file-system-safe, distinct sub-directory names.

Why not the ``filelock`` package: a refused lock must say *who* holds it (the pid and
the command line written into the lock file), and ``filelock`` neither records nor
reports the holder.
"""

from __future__ import annotations

import contextlib
import os
import re
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import ClassVar

from ehservo.errors import ConfigError

#: the lock file of a study's output directory
LOCK_NAME = ".ehservo.lock"


class StudyLock:
    """An exclusive lock on a study's output directory (``OUT/.ehservo.lock``), held while writing.

    ``fcntl.flock`` on the lock file: the kernel releases it when the holder exits, however
    (a SIGKILL included), so a lock is never stale; the file holds the holder's pid for the
    message. Re-entrant within a process (the CLI locks OUT around the study and its
    outputs, :func:`~ehservo.study.runner.run_batch` locks it again). Where ``fcntl`` is
    missing (Windows) no lock is taken.
    """

    _held: ClassVar[dict[str, tuple[int, int]]] = {}  # realpath -> (fd, depth)
    _guard: ClassVar[threading.Lock] = threading.Lock()

    def __init__(self, directory: str | Path, key: str = "--out") -> None:
        self.directory = Path(directory)
        self.key = key
        self._real = ""
        self.created_file = False  # this lock made OUT/.ehservo.lock (an error exit may remove it again)

    def __enter__(self) -> StudyLock:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - Windows
            return self
        self._real = os.path.realpath(self.directory)
        with self._guard:
            held = self._held.get(self._real)
            if held is not None:
                self._held[self._real] = (held[0], held[1] + 1)
                return self
            path = self.directory / LOCK_NAME
            try:
                existed = os.path.lexists(path)
                fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o644)
                self.created_file = not existed
            except OSError as exc:
                raise ConfigError(self.key, f"cannot create the lock file {path}: {exc.strerror}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                holder = os.read(fd, 64).decode("ascii", "replace").strip() or "?"
                os.close(fd)
                raise ConfigError(
                    self.key, f"{self.directory} is in use by another ehservo study (pid {holder}); wait for it to "
                    "finish or give another --out"
                ) from None
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
            self._held[self._real] = (fd, 1)
        return self

    def __exit__(self, *exc: object) -> None:
        if not self._real:
            return
        with self._guard:
            fd, depth = self._held[self._real]
            if depth > 1:
                self._held[self._real] = (fd, depth - 1)
                return
            del self._held[self._real]
            os.close(fd)  # releases the flock; the file stays (unlinking it would race a waiting process)


@contextlib.contextmanager
def output_directory(path: str | os.PathLike[str], key: str = "--out", *, lock: bool = False) -> Iterator[Path]:
    """:func:`~ehservo.outputs.check_output_dir`, undone if the block fails before writing anything.

    ``check_output_dir`` creates the directory (the only complete test that it can be
    created); if the block then raises (bad input found late, a full disk, Ctrl-C), the
    directories it created are removed again while they are empty, so a failed command
    leaves the file system as it found it. Directories with contents (a study's finished
    chunks, kept for resuming) are never removed.

    With ``lock`` the directory is a study's: :class:`StudyLock` is held for the block
    (every command that writes a study takes this one lock on its ``--out``). On failure
    a lock file this call created is removed again, while still held, so an error exit
    leaves ``--out`` as it was (not a directory holding only ``.ehservo.lock``).
    """
    from ehservo.outputs import check_output_dir

    created: list[Path] = []
    with contextlib.suppress(OSError, ValueError):
        candidate = Path(os.fspath(path)).absolute() if os.fspath(path) else None
        while candidate is not None and not os.path.lexists(candidate):
            created.append(candidate)
            candidate = candidate.parent if candidate.parent != candidate else None
    out = check_output_dir(path, key=key)
    try:
        study = StudyLock(out, key) if lock else None
        with study if study is not None else contextlib.nullcontext():
            try:
                yield out
            except BaseException:
                # still held, so nobody else can have taken it: an error exit writes nothing, no lock file either
                if study is not None and study.created_file:
                    with contextlib.suppress(OSError):
                        os.unlink(out / LOCK_NAME)
                raise
    except BaseException:
        for directory in created:  # deepest first
            try:
                os.rmdir(directory)
            except OSError:
                break
        raise


_UNSAFE_NAME = re.compile(r"[^A-Za-z0-9._+-]+")


def directory_names(scenarios: Sequence[str]) -> dict[str, str]:
    """A distinct, safe directory (and file) name under ``--out`` for each scenario name or file.

    A file is named by its stem, a built-in scenario by its name; characters outside
    ``[A-Za-z0-9._+-]`` become ``_`` and leading dots are dropped (a scenario given as
    ``../../s.txt`` once put its chunks outside ``--out``), and a name that repeats
    (``a/s.toml`` and ``b/s.toml``) gets ``-2``, ``-3``, ... so that two scenarios never
    share (and delete each other's) chunks.
    """
    out: dict[str, str] = {}
    used: set[str] = set()
    for scenario in scenarios:
        if scenario in out:
            continue
        looks_like_file = scenario.endswith(".toml") or "/" in scenario or os.sep in scenario
        stem = Path(scenario).stem if looks_like_file else scenario
        name = _UNSAFE_NAME.sub("_", stem).lstrip(".") or "scenario"
        candidate, k = name, 1
        while candidate in used:
            k += 1
            candidate = f"{name}-{k}"
        used.add(candidate)
        out[scenario] = candidate
    return out
