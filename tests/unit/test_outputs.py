"""Fault suite for output locations and atomic writing (ehservo.outputs).

A bad output location must be refused in one line before any work is done; a written
file must be complete or absent, whatever fails or interrupts the writing.
"""

from __future__ import annotations

import errno
import os
import signal
import stat
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehservo import outputs
from ehservo.errors import ConfigError
from ehservo.outputs import (
    STALE_TEMP_AGE_S,
    TEMP_MARKER,
    atomic_write_bytes,
    check_output_dir,
    cleanup_temp_files,
    current_umask,
    remove_stale,
    write_files_atomically,
)

KEY = "--out"
#: Written into files the tests point at; no part of it may appear in an error message.
SECRET = "SECRET-CONTENT-7f3a9c"
SECRET_MARK = SECRET[:14]
IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0
#: A process id above Linux's maximum (2**22), so certainly not a running process.
DEAD_PID = 999_999_999
LONG_NAME_CHARS = 5000
TOO_LONG_COMPONENT_CHARS = 300


def assert_clean_error(err: ConfigError, key: str = KEY) -> str:
    """The message is one line, names ``key`` and echoes no file content."""
    msg = str(err)
    assert "\n" not in msg and "\r" not in msg
    assert msg.startswith(f"{key}: ")
    assert SECRET_MARK not in msg
    return msg


def temp_files(directory: Path) -> list[str]:
    """This module's temporary files (and any other hidden .tmp file) left in ``directory``."""
    return sorted(p.name for p in directory.iterdir() if p.name.startswith(".") and p.name.endswith(".tmp"))


def _temp_name(name: str, pid: int, host: str | None = None) -> str:
    """A temporary-file name as this module writes it (for a given writer)."""
    host = outputs._host_tag() if host is None else host
    return f".{name}{TEMP_MARKER}{host}-{pid}-k3j_x9q2.tmp"


def mode_of(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


@pytest.fixture
def umask_027() -> Iterator[int]:
    old = os.umask(0o027)
    try:
        yield 0o027
    finally:
        os.umask(old)


# -- check_output_dir: the fault suite ---------------------------------------------------------


def _secret_file(tmp: Path) -> Path:
    path = tmp / "results.csv"
    path.write_text(SECRET, encoding="utf-8")
    return path


BAD_OUT_DIRS: list[Any] = [
    pytest.param(lambda tmp: str(_secret_file(tmp)), "exists and is a regular file, not a directory", id="is-a-file"),
    pytest.param(
        lambda tmp: str(_secret_file(tmp) / "sub" / "dir"), "is a regular file, not a directory", id="under-file"
    ),
    pytest.param(lambda tmp: "/dev/null", "exists and is a character device, not a directory", id="dev-null"),
    pytest.param(lambda tmp: "/proc/ehservo-test", "under /proc", id="proc"),
    pytest.param(lambda tmp: "/sys/ehservo-test/x", "under /sys", id="sys"),
    pytest.param(lambda tmp: "", "empty", id="empty"),
    pytest.param(lambda tmp: str(tmp / ("x" * LONG_NAME_CHARS)), "File name too long", id="5000-char-name"),
    pytest.param(lambda tmp: str(tmp / ("y" * TOO_LONG_COMPONENT_CHARS) / "z"), "File name too long", id="long-part"),
    pytest.param(lambda tmp: "/".join([str(tmp), *["d" * 200] * 25]), "at most 255 bytes per name", id="path-too-long"),
    pytest.param(lambda tmp: str(tmp / "a\0b"), "NUL character", id="nul"),
]


@pytest.mark.parametrize(("make", "expected"), BAD_OUT_DIRS)
def test_check_output_dir_faults(tmp_path: Path, make: Callable[[Path], str], expected: str) -> None:
    path = make(tmp_path)
    before = sorted(tmp_path.rglob("*"))
    with pytest.raises(ConfigError) as info:
        check_output_dir(path, KEY)
    msg = assert_clean_error(info.value)
    assert expected in msg
    assert sorted(tmp_path.rglob("*")) == before, "a refused location must not be created"


def test_path_is_named_in_message(tmp_path: Path) -> None:
    target = _secret_file(tmp_path)
    with pytest.raises(ConfigError) as info:
        check_output_dir(target, key="study.out")
    assert str(target) in assert_clean_error(info.value, key="study.out")


def test_5000_char_name_shows_limit(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as info:
        check_output_dir(tmp_path / ("x" * LONG_NAME_CHARS), KEY)
    msg = assert_clean_error(info.value)
    assert "at most 255 bytes per name" in msg and len(msg) < 500


def test_symlink_into_proc_is_refused(tmp_path: Path) -> None:
    (tmp_path / "link").symlink_to("/proc")
    with pytest.raises(ConfigError) as info:
        check_output_dir(tmp_path / "link" / "out", KEY)
    assert "under /proc" in assert_clean_error(info.value)


def test_dangling_symlink_is_refused(tmp_path: Path) -> None:
    (tmp_path / "out").symlink_to(tmp_path / "missing")
    with pytest.raises(ConfigError) as info:
        check_output_dir(tmp_path / "out", KEY)
    assert "symbolic link" in assert_clean_error(info.value)


@pytest.mark.skipif(IS_ROOT, reason="root ignores permission bits")
def test_read_only_directory_is_refused(tmp_path: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        for target in (ro, ro / "new"):
            with pytest.raises(ConfigError) as info:
                check_output_dir(target, KEY)
            assert "Permission denied" in assert_clean_error(info.value)
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o700)


def test_read_only_file_system_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Simulated with EROFS from the write probe, so that it is tested when running as root too."""

    def read_only(*args: Any, **kwargs: Any) -> tuple[int, str]:
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))

    monkeypatch.setattr(tempfile, "mkstemp", read_only)
    with pytest.raises(ConfigError) as info:
        check_output_dir(tmp_path, KEY)
    msg = assert_clean_error(info.value)
    assert "Read-only file system" in msg and str(tmp_path) in msg


def test_creates_missing_directories_and_leaves_nothing(tmp_path: Path) -> None:
    target = tmp_path / "a" / "b" / "c"
    assert check_output_dir(str(target)) == target
    assert target.is_dir() and list(target.iterdir()) == []
    assert check_output_dir(target) == target  # an existing directory is fine too


def test_relative_path_is_returned_as_given(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert check_output_dir("runs/today") == Path("runs/today")
    assert (tmp_path / "runs" / "today").is_dir()


# -- write_files_atomically --------------------------------------------------------------------


def test_writes_group(tmp_path: Path) -> None:
    out = tmp_path / "new" / "dir"
    write_files_atomically(out, {"a.csv": "t,u\r\n0,1\n", "b.bin": b"\x00\xff", "c.txt": "é"})
    assert (out / "a.csv").read_bytes() == b"t,u\r\n0,1\n"
    assert (out / "b.bin").read_bytes() == b"\x00\xff"
    assert (out / "c.txt").read_text(encoding="utf-8") == "é"
    assert temp_files(out) == []


def test_replaces_existing_files(tmp_path: Path) -> None:
    (tmp_path / "a.csv").write_text("old", encoding="utf-8")
    write_files_atomically(tmp_path, {"a.csv": "new"})
    assert (tmp_path / "a.csv").read_text(encoding="utf-8") == "new"


def test_umask_is_honoured(tmp_path: Path, umask_027: int) -> None:
    write_files_atomically(tmp_path, {"a.csv": "x"})
    atomic_write_bytes(tmp_path / "b.png", b"x")
    assert mode_of(tmp_path / "a.csv") == 0o640
    assert mode_of(tmp_path / "b.png") == 0o640


def test_umask_022_gives_0644(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        write_files_atomically(tmp_path, {"a.csv": "x"})
    finally:
        os.umask(old)
    assert mode_of(tmp_path / "a.csv") == 0o644


@pytest.mark.parametrize("use_proc", [True, False], ids=["proc-status", "umask-call"])
def test_current_umask(monkeypatch: pytest.MonkeyPatch, umask_027: int, use_proc: bool) -> None:
    if not use_proc:
        monkeypatch.setattr(outputs, "_PROC_STATUS", "/nonexistent/status")
    assert current_umask() == umask_027
    assert current_umask() == umask_027  # reading it does not change it


class _FailOnCall:
    """Replacement for an os function that fails on the n-th call and delegates otherwise."""

    def __init__(self, real: Callable[..., Any], fail_on: int, exc: BaseException | Callable[[], None]) -> None:
        self.real, self.fail_on, self.exc, self.calls = real, fail_on, exc, 0

    def __call__(self, *args: Any) -> Any:
        self.calls += 1
        if self.calls == self.fail_on:
            if isinstance(self.exc, BaseException):
                raise self.exc
            self.exc()
        return self.real(*args)


def _old_results(out: Path) -> dict[str, str]:
    old = {"a.csv": "old a", "b.csv": "old b"}
    for name, text in old.items():
        (out / name).write_text(text, encoding="utf-8")
    return old


def _contents(out: Path) -> dict[str, str]:
    return {p.name: p.read_text(encoding="utf-8") for p in sorted(out.iterdir()) if p.is_file()}


NEW = {"a.csv": "new a " * 1000, "b.csv": "new b " * 1000, "c.csv": "new c"}
ENOSPC = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


@pytest.mark.parametrize("fail_on", [1, 2, 3], ids=["first-file", "second-file", "third-file"])
def test_enospc_in_fsync_leaves_old_results(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fail_on: int) -> None:
    old = _old_results(tmp_path)
    monkeypatch.setattr(os, "fsync", _FailOnCall(os.fsync, fail_on, ENOSPC))
    with pytest.raises(ConfigError) as info:
        write_files_atomically(tmp_path, NEW)
    msg = assert_clean_error(info.value)
    assert "No space left on device" in msg and list(NEW)[fail_on - 1] in msg
    assert temp_files(tmp_path) == []
    assert _contents(tmp_path) == old, "no target may be touched, none half-written"


def test_enospc_in_partial_write_leaves_no_partial_target(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    real_write = os.write
    calls = {"n": 0}

    def write_half_then_fail(fd: int, data: Any) -> int:
        calls["n"] += 1
        if calls["n"] == 1:
            return real_write(fd, bytes(data[: len(data) // 2]))
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "write", write_half_then_fail)
    with pytest.raises(ConfigError) as info:
        write_files_atomically(tmp_path, {"big.csv": "x" * 10_000})
    assert "No space left on device" in assert_clean_error(info.value)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "exc",
    [KeyboardInterrupt(), SystemExit(3), MemoryError(), RuntimeError("boom")],
    ids=["KeyboardInterrupt", "SystemExit", "MemoryError", "RuntimeError"],
)
@pytest.mark.parametrize("fail_on", [1, 2], ids=["first-file", "second-file"])
def test_interrupt_mid_write_leaves_old_results(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, exc: BaseException, fail_on: int
) -> None:
    old = _old_results(tmp_path)
    monkeypatch.setattr(os, "fsync", _FailOnCall(os.fsync, fail_on, exc))
    with pytest.raises(type(exc)):
        write_files_atomically(tmp_path, NEW)
    assert temp_files(tmp_path) == []
    assert _contents(tmp_path) == old


def test_sigint_from_signal_handler_mid_write(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A real SIGINT delivered while a file is being written (Python's handler raises KeyboardInterrupt)."""
    old = _old_results(tmp_path)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        monkeypatch.setattr(os, "fsync", _FailOnCall(os.fsync, 2, lambda: signal.raise_signal(signal.SIGINT)))
        with pytest.raises(KeyboardInterrupt):
            write_files_atomically(tmp_path, NEW)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert temp_files(tmp_path) == []
    assert _contents(tmp_path) == old


def test_rename_failure_removes_temp_files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    old = _old_results(tmp_path)
    monkeypatch.setattr(os, "replace", _FailOnCall(os.replace, 1, OSError(errno.EXDEV, os.strerror(errno.EXDEV))))
    with pytest.raises(ConfigError) as info:
        write_files_atomically(tmp_path, NEW)
    assert "Invalid cross-device link" in assert_clean_error(info.value)
    assert temp_files(tmp_path) == []
    assert _contents(tmp_path) == old


def test_target_that_is_a_directory_is_refused_before_writing(tmp_path: Path) -> None:
    (tmp_path / "b.csv").mkdir()
    (tmp_path / "a.csv").write_text("old a", encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        write_files_atomically(tmp_path, {"a.csv": "new", "b.csv": "new"})
    assert "is a directory" in assert_clean_error(info.value)
    assert (tmp_path / "a.csv").read_text(encoding="utf-8") == "old a"
    assert temp_files(tmp_path) == []


def test_too_long_name_is_refused_before_writing(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as info:
        write_files_atomically(tmp_path, {"a.csv": "new", "x" * TOO_LONG_COMPONENT_CHARS: "new"})
    assert "File name too long" in assert_clean_error(info.value)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", ["n" * 250, "é" * 127], ids=["250-ascii", "254-bytes-utf8"])
def test_long_name_within_limit_works(tmp_path: Path, name: str) -> None:
    """The temporary name is longer than the target's; it must not push a valid name over the limit."""
    write_files_atomically(tmp_path, {name: "x"})
    assert (tmp_path / name).read_text(encoding="utf-8") == "x"


@pytest.mark.parametrize("name", ["", ".", "..", "a/b", "../escape", "x\0y", _temp_name("a.csv", 1)])
def test_invalid_file_names(tmp_path: Path, name: str) -> None:
    with pytest.raises(ConfigError) as info:
        write_files_atomically(tmp_path / "out", {name: "x"})
    assert "plain file name" in assert_clean_error(info.value)
    assert list(tmp_path.iterdir()) == []


def test_out_dir_under_a_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as info:
        write_files_atomically(_secret_file(tmp_path) / "sub", {"a.csv": "x"})
    assert "cannot create output directory" in assert_clean_error(info.value)


def test_wrong_content_type_is_a_programming_error(tmp_path: Path) -> None:
    with pytest.raises(TypeError):
        write_files_atomically(tmp_path, {"a.csv": 3})  # type: ignore[dict-item]


def test_atomic_write_bytes(tmp_path: Path) -> None:
    target = tmp_path / "sub" / "plot.png"
    atomic_write_bytes(target, b"one")
    atomic_write_bytes(target, b"two")
    assert target.read_bytes() == b"two"
    assert temp_files(target.parent) == []


@settings(max_examples=30, deadline=None)
@given(
    st.dictionaries(
        st.text(alphabet="abcxyz019._-", min_size=1, max_size=40).filter(lambda n: n not in (".", "..")),
        st.binary(max_size=200) | st.text(max_size=200),
        max_size=6,
    )
)
def test_group_round_trip(group: dict[str, str | bytes]) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        write_files_atomically(out, group)
        for name, content in group.items():
            expected = content.encode("utf-8") if isinstance(content, str) else content
            assert (out / name).read_bytes() == expected
        assert sorted(p.name for p in out.iterdir()) == sorted(group)


# -- cleanup of leftovers -----------------------------------------------------------------------


def _touch(path: Path, age_s: float = 0.0) -> Path:
    path.write_bytes(b"partial")
    if age_s:
        then = time.time() - age_s
        os.utime(path, (then, then))
    return path


def test_cleanup_temp_files(tmp_path: Path) -> None:
    me = os.getpid()
    dead = _touch(tmp_path / _temp_name("a.csv", DEAD_PID))
    live = _touch(tmp_path / _temp_name("b.csv", me))
    old_live = _touch(tmp_path / _temp_name("c.csv", me), age_s=2 * STALE_TEMP_AGE_S)
    other_host = _touch(tmp_path / _temp_name("d.csv", DEAD_PID, host="0123abcd"))
    old_other_host = _touch(tmp_path / _temp_name("e.csv", DEAD_PID, host="0123abcd"), age_s=2 * STALE_TEMP_AGE_S)
    other = _touch(tmp_path / ".someone-else.tmp")
    result = _touch(tmp_path / "a.csv")
    directory = tmp_path / _temp_name("f", DEAD_PID)
    directory.mkdir()
    assert sorted(cleanup_temp_files(tmp_path)) == sorted([dead.name, old_live.name, old_other_host.name])
    assert live.exists() and other_host.exists() and other.exists() and result.exists()
    assert directory.is_dir()
    assert cleanup_temp_files(tmp_path / "missing") == []


def test_temp_names_are_recognised(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The names the module writes are the names it cleans up (a killed writer, simulated)."""
    monkeypatch.setattr(os, "replace", _FailOnCall(os.replace, 1, SystemExit(9)))
    monkeypatch.setattr(os, "unlink", lambda *a, **k: None)  # as if killed before cleaning up
    with pytest.raises(SystemExit):
        write_files_atomically(tmp_path, {"a.csv": "x"})
    monkeypatch.undo()
    (leftover,) = temp_files(tmp_path)
    monkeypatch.setattr(outputs, "_writer_alive", lambda host, pid: False)
    assert cleanup_temp_files(tmp_path) == [leftover]


def test_write_cleans_up_leftovers_of_a_killed_run(tmp_path: Path) -> None:
    leftover = _touch(tmp_path / _temp_name("a.csv", DEAD_PID))
    write_files_atomically(tmp_path, {"a.csv": "new"})
    assert not leftover.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv"]


# -- stale outputs ------------------------------------------------------------------------------


def _plots(out: Path, names: list[str]) -> None:
    for name in names:
        (out / name).write_bytes(b"png")


def test_remove_stale(tmp_path: Path) -> None:
    _plots(tmp_path, ["plot_1.png", "plot_2.png", "plot_3.png", "summary.csv"])
    (tmp_path / "plot_dir.png").mkdir()
    temp = _touch(tmp_path / _temp_name("plot_9.png", os.getpid()))
    removed = remove_stale(tmp_path, {"plot_1.png"}, ["plot_*.png", "*.tmp"])
    assert removed == ["plot_2.png", "plot_3.png"]
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_file()) == sorted(["plot_1.png", "summary.csv", temp.name])
    assert (tmp_path / "plot_dir.png").is_dir()
    assert remove_stale(tmp_path / "missing", set(), ["*.png"]) == []


@pytest.mark.parametrize("pattern", ["", "../*.png", "sub/*.png"])
def test_remove_stale_refuses_patterns_with_directories(tmp_path: Path, pattern: str) -> None:
    with pytest.raises(ConfigError) as info:
        remove_stale(tmp_path, set(), [pattern])
    assert "pattern" in assert_clean_error(info.value)


def test_group_replaces_older_study(tmp_path: Path) -> None:
    _plots(tmp_path, ["plot_1.png", "plot_2.png", "plot_3.png", "notes.txt"])
    write_files_atomically(tmp_path, {"plot_1.png": b"new", "results.csv": "x"}, stale_patterns=["plot_*.png"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt", "plot_1.png", "results.csv"]
    assert (tmp_path / "plot_1.png").read_bytes() == b"new"


def test_failed_group_keeps_older_study(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Stale files are removed only after the new group is in place."""
    _plots(tmp_path, ["plot_1.png", "plot_2.png"])
    monkeypatch.setattr(os, "fsync", _FailOnCall(os.fsync, 1, ENOSPC))
    with pytest.raises(ConfigError):
        write_files_atomically(tmp_path, {"plot_1.png": b"new"}, stale_patterns=["plot_*.png"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plot_1.png", "plot_2.png"]
    assert (tmp_path / "plot_1.png").read_bytes() == b"png"
