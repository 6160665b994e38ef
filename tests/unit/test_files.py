"""Fault suite for safe input reading (ehservo.config.files).

Every bad input must give one ConfigError line that names the key and what is allowed,
never a traceback, never a hang and never the contents of the file.
"""

from __future__ import annotations

import errno
import json
import os
import socket
import stat
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehservo.config import files
from ehservo.config.files import (
    INT64_MAX,
    INT64_MIN,
    MAX_CSV_BYTES,
    MAX_TOML_BYTES,
    MAX_TOML_DEPTH,
    load_toml,
    loads_toml,
    read_csv_text,
    read_text,
    show_path,
)
from ehservo.errors import ConfigError

T = TypeVar("T")

KEY = "--config"
#: Written into every test file; no part of it may appear in an error message.
SECRET = "SECRET-CONTENT-7f3a9c"
SECRET_MARK = SECRET[:14]
#: Longest a read may take before it counts as hanging (it should return at once).
DEADLINE_S = 2.0
IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0
DEEP = 100_000


def assert_clean_error(err: ConfigError, key: str = KEY, *forbidden: str) -> str:
    """The message is one line, names ``key`` and echoes no file content."""
    msg = str(err)
    assert "\n" not in msg and "\r" not in msg
    assert key in msg
    for text in (SECRET_MARK, *forbidden):
        assert text not in msg
    return msg


def run_with_deadline(fn: Callable[[], T], release_fifo: Path | None = None) -> T:
    """Run ``fn`` in a thread; fail (instead of hanging the suite) if it does not return in time."""
    outcome: dict[str, Any] = {}

    def target() -> None:
        try:
            outcome["value"] = fn()
        except BaseException as exc:
            outcome["error"] = exc

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(DEADLINE_S)
    if thread.is_alive():
        if release_fifo is not None:  # a writer unblocks a reader stuck in open() or read()
            os.close(os.open(release_fifo, os.O_WRONLY | os.O_NONBLOCK))
            thread.join(DEADLINE_S)
        pytest.fail(f"call did not return within {DEADLINE_S} s (it hangs)")
    if "error" in outcome:
        raise outcome["error"]
    return outcome["value"]


def expect_error(fn: Callable[[], object], key: str = KEY, release_fifo: Path | None = None) -> str:
    with pytest.raises(ConfigError) as info:
        run_with_deadline(fn, release_fifo)
    return assert_clean_error(info.value, key)


# -- read_text: the fault suite ---------------------------------------------------------------


def _missing(tmp: Path) -> tuple[Path, dict[str, Any]]:
    return tmp / "nope.toml", {}


def _directory(tmp: Path) -> tuple[Path, dict[str, Any]]:
    (tmp / "d").mkdir()
    return tmp / "d", {}


def _dev_zero(tmp: Path) -> tuple[Path, dict[str, Any]]:
    return Path("/dev/zero"), {}


def _link_to_dev_zero(tmp: Path) -> tuple[Path, dict[str, Any]]:
    (tmp / "zero.toml").symlink_to("/dev/zero")
    return tmp / "zero.toml", {}


def _socket(tmp: Path) -> tuple[Path, dict[str, Any]]:
    path = tmp / "s.sock"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    sock.bind(str(path))
    sock.close()
    return path, {}


def _too_large(tmp: Path) -> tuple[Path, dict[str, Any]]:
    path = tmp / "big.toml"
    path.write_text(SECRET[:17].ljust(17, "x"), encoding="utf-8")
    return path, {"max_bytes": 16}


def _non_utf8(tmp: Path) -> tuple[Path, dict[str, Any]]:
    path = tmp / "latin1.toml"
    path.write_bytes(f"s = '{SECRET}'\n".encode() + b"t = '\xff\xfe caf\xe9'\n")
    return path, {}


def _truncated_utf8(tmp: Path) -> tuple[Path, dict[str, Any]]:
    path = tmp / "cut.toml"
    path.write_bytes(f"s = '{SECRET}'".encode() + "é".encode()[:1])
    return path, {}


def _nul_in_path(tmp: Path) -> tuple[Path, dict[str, Any]]:
    return tmp / "a\0b.toml", {}


def _unreadable(tmp: Path) -> tuple[Path, dict[str, Any]]:
    path = tmp / "secret.toml"
    path.write_text(SECRET, encoding="utf-8")
    path.chmod(0)
    return path, {}


FAULTS = [
    pytest.param(_missing, "No such file or directory", id="missing"),
    pytest.param(_directory, "is a directory, not a regular file", id="directory"),
    pytest.param(_dev_zero, "is a character device, not a regular file", id="dev-zero"),
    pytest.param(_link_to_dev_zero, "is a character device, not a regular file", id="symlink-to-dev-zero"),
    pytest.param(_socket, "is a socket, not a regular file", id="socket"),
    pytest.param(_too_large, "is 17 bytes, more than the limit of 16 bytes", id="too-large"),
    pytest.param(_non_utf8, "not UTF-8 text: invalid byte at offset", id="non-utf8"),
    pytest.param(_truncated_utf8, "not UTF-8 text: invalid byte at offset", id="truncated-utf8"),
    pytest.param(_nul_in_path, "NUL character", id="nul-in-path"),
    pytest.param(
        _unreadable,
        "Permission denied",
        id="unreadable",
        marks=pytest.mark.skipif(IS_ROOT, reason="root can read any file"),
    ),
]


@pytest.mark.parametrize(("make", "expected"), FAULTS)
def test_read_text_faults(tmp_path: Path, make: Callable[[Path], tuple[Path, dict[str, Any]]], expected: str) -> None:
    path, kwargs = make(tmp_path)
    msg = expect_error(lambda: read_text(path, KEY, **kwargs))
    assert msg.startswith(f"{KEY}: ")
    assert expected in msg


def test_non_utf8_names_offset_and_line(tmp_path: Path) -> None:
    path, _ = _non_utf8(tmp_path)
    offset = path.read_bytes().index(b"\xff")
    msg = expect_error(lambda: read_text(path, KEY, what="TOML file"))
    assert f"offset {offset} (line 2)" in msg
    assert "TOML file" in msg and "caf" not in msg


def test_fifo_does_not_hang(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    msg = expect_error(lambda: read_text(fifo, KEY), release_fifo=fifo)
    assert "FIFO" in msg and "not a regular file" in msg


def test_fifo_swapped_in_after_stat_does_not_hang(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A regular file replaced by a FIFO between stat() and open(): O_NONBLOCK and fstat() catch it."""
    regular = tmp_path / "regular.toml"
    regular.write_text("a = 1\n", encoding="utf-8")
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    real_stat = os.stat

    def stat_sees_regular_file(path: Any, *args: Any, **kwargs: Any) -> os.stat_result:
        return real_stat(regular if Path(path) == fifo else path, *args, **kwargs)

    monkeypatch.setattr(os, "stat", stat_sees_regular_file)
    msg = expect_error(lambda: read_text(fifo, KEY), release_fifo=fifo)
    assert "FIFO" in msg


def test_permission_denied_is_reported_even_for_root(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "secret.toml"
    path.write_text(SECRET, encoding="utf-8")

    def denied(p: Any, *args: Any, **kwargs: Any) -> int:
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(p))

    monkeypatch.setattr(os, "open", denied)
    msg = expect_error(lambda: read_text(path, KEY))
    assert "Permission denied" in msg and str(path) in msg


def test_reads_at_most_limit_plus_one_bytes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A file that is (or pretends to be) small when checked but is large when read."""
    path = tmp_path / "growing.toml"
    path.write_bytes(b"x" * 10_000)
    limit = 16
    real_stat, real_fstat, real_read = os.stat, os.fstat, os.read
    requested: list[int] = []

    def tiny(result: os.stat_result) -> os.stat_result:
        fields = list(result)
        fields[stat.ST_SIZE] = 0
        return os.stat_result(fields)

    def fake_read(fd: int, n: int) -> bytes:
        requested.append(n)
        return real_read(fd, n)

    monkeypatch.setattr(os, "stat", lambda p, *a, **k: tiny(real_stat(p, *a, **k)))
    monkeypatch.setattr(os, "fstat", lambda fd: tiny(real_fstat(fd)))
    monkeypatch.setattr(os, "read", fake_read)
    msg = expect_error(lambda: read_text(path, KEY, max_bytes=limit))
    assert "growing" in msg and f"limit of {limit} bytes" in msg
    assert sum(requested) <= limit + 1


def test_size_limit_is_inclusive(tmp_path: Path) -> None:
    path = tmp_path / "exact.toml"
    path.write_text("x" * 16, encoding="utf-8")
    assert read_text(path, KEY, max_bytes=16) == "x" * 16


def test_bom_is_dropped_and_newlines_kept(tmp_path: Path) -> None:
    path = tmp_path / "bom.csv"
    path.write_bytes(b"\xef\xbb\xbft,u\r\n0,1\r\n")
    assert read_csv_text(path, "controller.file") == "t,u\r\n0,1\r\n"


def test_csv_limit(tmp_path: Path) -> None:
    path = tmp_path / "u.csv"
    path.write_text("t,u\n0,1\n", encoding="utf-8")
    msg = expect_error(lambda: read_csv_text(path, "controller.file", max_bytes=4), key="controller.file")
    assert "CSV file" in msg and "limit of 4 bytes" in msg
    assert MAX_CSV_BYTES > MAX_TOML_BYTES


def test_message_shows_hostile_path_on_one_line(tmp_path: Path) -> None:
    path = tmp_path / "evil\nERROR: forged line.toml"
    msg = expect_error(lambda: read_text(path, KEY))
    assert "\\n" in msg


def test_long_path_is_shortened() -> None:
    shown = show_path("/" + "x" * 5000)
    assert len(shown) < 200 and "5001 characters" in shown


def test_negative_limit_is_a_programming_error(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="max_bytes"):
        read_text(tmp_path, KEY, max_bytes=-1)


@settings(max_examples=50, deadline=None)
@given(st.text())
def test_read_text_round_trips_any_utf8_text(text: str) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "t.txt"
        path.write_bytes(text.encode("utf-8"))
        assert read_text(path, KEY) == text.removeprefix("\ufeff")


@settings(max_examples=50, deadline=None)
@given(st.binary(max_size=64))
def test_read_text_never_raises_anything_but_config_error(data: bytes) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "b.bin"
        path.write_bytes(data)
        try:
            assert read_text(path, KEY).encode("utf-8") == data.removeprefix(b"\xef\xbb\xbf")
        except ConfigError as err:
            assert "invalid byte at offset" in assert_clean_error(err)


# -- TOML ----------------------------------------------------------------------------------


PASSWD = "root:x:0:0:root:/root:/bin/bash\ndaemon:x:1:1:daemon:/usr/sbin:/usr/sbin/nologin\n"

TOML_FAULTS = [
    pytest.param(f"s = '{SECRET}'\na = " + "[" * DEEP, KEY, "nested too deeply", id="deep-arrays"),
    pytest.param(f"s = '{SECRET}'\na = " + "{b=" * DEEP, KEY, "nested too deeply", id="deep-inline-tables"),
    pytest.param(f"s = '{SECRET}'\n" + "a." * DEEP + "a = 1\n", KEY, "dotted parts", id="deep-dotted-key"),
    pytest.param(f"s = '{SECRET}'\n[" + "a." * DEEP + "a]\n", KEY, "dotted parts", id="deep-table-header"),
    pytest.param(f"s = '{SECRET}'\n" + '"\\"".' * DEEP + "a = 1\n", KEY, "dotted parts", id="deep-quoted-key"),
    pytest.param(
        f"s = '{SECRET}'\n[" + ".".join(["t"] * (MAX_TOML_DEPTH + 1)) + "]\n",
        KEY,
        f"more than {MAX_TOML_DEPTH} dotted parts",
        id="tables-one-too-deep",
    ),
    pytest.param(
        f"s = '{SECRET}'\nx = " + "[" * (MAX_TOML_DEPTH + 1) + "]" * (MAX_TOML_DEPTH + 1),
        KEY,
        f"at most {MAX_TOML_DEPTH} levels",
        id="arrays-one-too-deep",
    ),
    pytest.param(f"s = '{SECRET}'\n[plant]\nk = {2**70}\n", "plant.k", "integer out of range", id="int-2**70"),
    pytest.param(
        f"s = '{SECRET}'\n[plant]\nk = {INT64_MAX + 1}\n", "plant.k", "integer out of range", id="int64-max+1"
    ),
    pytest.param(
        f"s = '{SECRET}'\n[plant]\nk = [1, {INT64_MIN - 1}]\n", "plant.k[1]", "integer out of range", id="int64-min-1"
    ),
    pytest.param(f"s = '{SECRET}'\na.b = {{c = 0x{'f' * 20}}}\n", "a.b.c", "integer out of range", id="hex-in-inline"),
    pytest.param(f"s = '{SECRET}'\na = {'9' * 5000}\n", KEY, "too many digits", id="5000-digit-int"),
    pytest.param(f"s = '{SECRET}'\ns = 2\n", KEY, "malformed TOML", id="duplicate-key"),
    pytest.param(PASSWD, KEY, "malformed TOML", id="passwd"),
    pytest.param(f"s = '{SECRET}", KEY, "malformed TOML", id="unterminated-string"),
    pytest.param(f"s = '{SECRET}'\nx = 1979-02-30\n", KEY, "malformed TOML", id="invalid-date"),
]


@pytest.mark.parametrize(("text", "key", "expected"), TOML_FAULTS)
def test_load_toml_faults(tmp_path: Path, text: str, key: str, expected: str) -> None:
    path = tmp_path / "study.toml"
    path.write_text(text, encoding="utf-8")
    msg = expect_error(lambda: load_toml(path, KEY), key=key)
    assert expected in msg
    assert str(path) in msg and KEY in msg
    assert "root:x" not in msg and "/bin/bash" not in msg


def test_malformed_toml_gives_position(tmp_path: Path) -> None:
    path = tmp_path / "passwd"
    path.write_text(PASSWD, encoding="utf-8")
    msg = expect_error(lambda: load_toml(path, KEY))
    assert "line 1, column 5" in msg


def test_out_of_range_key_path_is_quoted_when_needed() -> None:
    with pytest.raises(ConfigError) as info:
        loads_toml(f'[plant]\n"odd key".k = {2**64}\n', "x.toml", KEY)
    assert info.value.key == 'plant."odd key".k'
    assert_clean_error(info.value, 'plant."odd key".k')


def test_load_toml_reports_unreadable_file_with_key(tmp_path: Path) -> None:
    msg = expect_error(lambda: load_toml(tmp_path / "missing.toml", KEY))
    assert "TOML file" in msg and "No such file or directory" in msg


def test_toml_file_limit_applies(tmp_path: Path) -> None:
    path = tmp_path / "huge.toml"
    with path.open("wb") as fh:
        fh.truncate(MAX_TOML_BYTES + 1)
    msg = expect_error(lambda: load_toml(path, KEY))
    assert f"{MAX_TOML_BYTES + 1} bytes" in msg and "1 MiB" in msg


@pytest.mark.parametrize(
    "text",
    [
        pytest.param(f"[plant]\nk = {INT64_MAX}\nj = {INT64_MIN}\n", id="int64-bounds"),
        pytest.param(".".join(["a"] * MAX_TOML_DEPTH) + " = 1\n", id="deepest-dotted-key"),
        pytest.param("x = " + "[" * (MAX_TOML_DEPTH - 1) + "]" * (MAX_TOML_DEPTH - 1), id="deepest-array"),
        pytest.param("s = '" + ".".join(["x"] * 1000) + "'\n", id="dots-in-literal-string"),
        pytest.param('s = "' + ".".join(["x"] * 1000) + '"\n', id="dots-in-basic-string"),
        pytest.param('s = """\n' + ".".join(["x"] * 1000) + '\n"""\n', id="dots-in-multiline-string"),
        pytest.param("# " + ".".join(["x"] * 1000) + "\ns = 1\n", id="dots-in-comment"),
        pytest.param("\ufeffs = 1\n", id="bom"),
        pytest.param("t = 1979-05-27T07:32:00.999-07:00\nf = [1.5, 2.5e3, inf]\n", id="dates-and-floats"),
    ],
)
def test_loads_toml_accepts_valid_documents(text: str) -> None:
    assert isinstance(loads_toml(text, "ok.toml", KEY), dict)


def test_loads_toml_result() -> None:
    assert loads_toml("[plant]\nk = 3\nv = [1, 2.5]\n", "x.toml", KEY) == {"plant": {"k": 3, "v": [1, 2.5]}}


@settings(max_examples=100, deadline=None)
@given(st.integers(min_value=-(2**80), max_value=2**80))
def test_integer_range_property(value: int) -> None:
    text = f"[plant]\nk = [0, {{v = {value}}}]\n"
    if INT64_MIN <= value <= INT64_MAX:
        assert loads_toml(text, "p.toml", KEY) == {"plant": {"k": [0, {"v": value}]}}
    else:
        with pytest.raises(ConfigError) as info:
            loads_toml(text, "p.toml", KEY)
        assert info.value.key == "plant.k[1].v"
        assert str(value) not in str(info.value)


# Characters TOML basic strings cannot hold unescaped but JSON leaves unescaped.
_TOML_ONLY_ESCAPES = "\x7f"


@settings(max_examples=100, deadline=None)
@given(st.text().filter(lambda s: _TOML_ONLY_ESCAPES not in s))
def test_strings_never_count_as_nesting(value: str) -> None:
    """The dotted-key guard must never reject a valid document because of string contents."""
    text = f"s = {json.dumps(value, ensure_ascii=False)}\nt = {json.dumps(value + '.a' * 50, ensure_ascii=False)}\n"
    assert loads_toml(text, "s.toml", KEY) == {"s": value, "t": value + ".a" * 50}


def test_guard_is_fast_on_a_full_size_dotted_key() -> None:
    text = "a" + ".a" * (MAX_TOML_BYTES // 2 - 4) + " = 1\n"
    msg = expect_error(lambda: loads_toml(text, "big.toml", KEY))
    assert "dotted parts" in msg


def test_module_exports_limits() -> None:
    assert files.MAX_TEXT_BYTES == MAX_TOML_BYTES
    assert (INT64_MIN, INT64_MAX) == (-(2**63), 2**63 - 1)
