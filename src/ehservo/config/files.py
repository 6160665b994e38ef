"""Safe reading of the files a user hands to ehservo (TOML configurations, CSV signals).

A wrong path must cost the user one line naming the option and what is allowed, never a
traceback, a hang or an out-of-memory kill. The dangers this module guards against:

* **Not a regular file.** ``/dev/zero`` never ends, a FIFO blocks ``open`` until a writer
  appears, a directory cannot be read. The path is checked with :func:`os.stat` *before*
  it is opened, opened with ``O_NONBLOCK`` (so a FIFO swapped in after the check cannot
  block ``open``) and checked again on the open descriptor.
* **Huge files.** The size is checked before reading and at most ``max_bytes + 1`` bytes
  are ever read, so a file that grows while being read is caught too.
* **Wrong encoding.** Text is decoded as strict UTF-8; the error names the byte offset
  and line, never the bytes themselves.
* **Pathological TOML.** Python's :mod:`tomllib` recurses once per nested array or
  inline table (``RecursionError``), needs time and memory quadratic in the number of
  parts of a dotted key (``a.a.a…`` of 1 MiB exhausts many GiB), and accepts integers of
  any size. :func:`loads_toml` turns all of these into a :class:`ConfigError`.

Error messages never include the contents of the file: a wrong file such as
``/etc/passwd`` must not be echoed onto the terminal or into a log.
"""

from __future__ import annotations

import os
import re
import stat
import tomllib
from typing import Any

from ehservo.errors import ConfigError

__all__ = [
    "INT64_MAX",
    "INT64_MIN",
    "MAX_CSV_BYTES",
    "MAX_TEXT_BYTES",
    "MAX_TOML_BYTES",
    "MAX_TOML_DEPTH",
    "file_kind",
    "load_toml",
    "loads_toml",
    "os_reason",
    "read_csv_text",
    "read_text",
    "show_path",
]

StrPath = str | os.PathLike[str]

KIB = 1024
MIB = 1024 * KIB

#: Largest TOML file accepted. ehservo's own configurations are a few KiB; 1 MiB leaves
#: room for long parameter sweeps while keeping :mod:`tomllib` (pure Python, about one
#: second per MiB) fast and its memory use small.
MAX_TOML_BYTES = 1 * MIB

#: Largest CSV file accepted. A measured signal of 10⁶ samples with a few columns is about
#: 30 MiB of text; 64 MiB admits that with headroom yet cannot exhaust memory when the
#: text and the parsed float arrays are held at the same time.
MAX_CSV_BYTES = 64 * MIB

#: Default limit of :func:`read_text`: the small-file limit, because a caller that does not
#: say what it reads should not be able to pull large files into memory by accident.
MAX_TEXT_BYTES = MAX_TOML_BYTES

#: Deepest nesting of tables and arrays accepted in a TOML file (also the most parts a
#: dotted key may have). ehservo's configurations nest three levels; 32 is far beyond any
#: sensible file, yet keeps the quadratic cost of dotted keys in :mod:`tomllib` negligible
#: (a 1 MiB file of 32-part keys parses in under two seconds).
MAX_TOML_DEPTH = 32

#: Range of a signed 64-bit integer. TOML requires integers to fit (and other TOML readers
#: and the numerical code downstream assume it), but :mod:`tomllib` returns Python ints
#: of any size.
INT64_MIN = -(2**63)
INT64_MAX = 2**63 - 1

#: Bytes requested per ``read`` call; large enough to read the biggest allowed file in a
#: few dozen system calls, small enough not to over-allocate for small files.
_READ_CHUNK_BYTES = 1 * MIB

#: Longest path shown in a message; longer ones are shortened in the middle so that the
#: message stays one readable line (a 5000-character path is still recognisable).
_MAX_SHOWN_PATH_CHARS = 160
_SHOWN_PATH_TAIL_CHARS = 40

#: Longest part of a tomllib error message kept. Its messages name the position and at
#: most a key or one character; the cap keeps a pathological key from flooding the line.
_MAX_TOML_DETAIL_CHARS = 200

#: How many leading parts of an over-deep key path are named in the message.
_SHOWN_KEY_PARTS = 4

_UTF8_BOM = b"\xef\xbb\xbf"

# Flags for opening a file that may turn out to be a FIFO or a terminal: O_NONBLOCK makes
# open() of a FIFO return at once instead of waiting for a writer, O_NOCTTY keeps a
# terminal from becoming the controlling terminal, O_BINARY (Windows only) avoids newline
# translation. Flags a platform lacks are 0.
_OPEN_FLAGS = (
    os.O_RDONLY
    | getattr(os, "O_NONBLOCK", 0)
    | getattr(os, "O_NOCTTY", 0)
    | getattr(os, "O_CLOEXEC", 0)
    | getattr(os, "O_BINARY", 0)
)

_FILE_KINDS = (
    (stat.S_ISDIR, "directory"),
    (stat.S_ISFIFO, "FIFO (named pipe)"),
    (stat.S_ISCHR, "character device"),
    (stat.S_ISBLK, "block device"),
    (stat.S_ISSOCK, "socket"),
    (stat.S_ISLNK, "symbolic link"),
    (stat.S_ISREG, "regular file"),
)


def show_path(path: StrPath) -> str:
    """Render a path for a one-line error message.

    Paths are user input: one with a newline or other control character is shown as a
    Python string literal so that the message stays one line and cannot forge further
    output lines; one longer than a screen line is shortened in the middle.

    Parameters
    ----------
    path:
        The path as the user gave it.

    Returns
    -------
    str
        Printable, single-line rendering of ``path``.
    """
    text = os.fsdecode(os.fspath(path))
    if not text.isprintable():
        text = repr(text)
    if len(text) > _MAX_SHOWN_PATH_CHARS:
        head = _MAX_SHOWN_PATH_CHARS - _SHOWN_PATH_TAIL_CHARS - 1
        text = f"{text[:head]}…{text[-_SHOWN_PATH_TAIL_CHARS:]} ({len(text)} characters)"
    return text


def file_kind(mode: int) -> str:
    """Name the type of a file from its ``st_mode``, e.g. ``"FIFO (named pipe)"``.

    Parameters
    ----------
    mode:
        ``st_mode`` of an :func:`os.stat` or :func:`os.lstat` result.

    Returns
    -------
    str
        A phrase fit for "is a …" in an error message.
    """
    for test, name in _FILE_KINDS:
        if test(mode):
            return name
    return "file of unknown type"


def os_reason(exc: OSError) -> str:
    """The operating system's one-line reason for ``exc`` (e.g. "Permission denied").

    ``exc.strerror`` rather than ``str(exc)``: the latter repeats the path, which the
    caller's message already names (shortened and made printable by :func:`show_path`).

    Parameters
    ----------
    exc:
        The error.

    Returns
    -------
    str
        The reason, without the file name.
    """
    if exc.strerror:
        return exc.strerror
    if exc.errno is not None:
        return os.strerror(exc.errno)
    return type(exc).__name__


def _size_text(n_bytes: int) -> str:
    """``n_bytes`` in the largest binary unit that keeps it >= 1, for messages."""
    if n_bytes >= MIB:
        return f"{n_bytes / MIB:g} MiB"
    if n_bytes >= KIB:
        return f"{n_bytes / KIB:g} KiB"
    return f"{n_bytes} bytes"


def _too_large(key: str, what: str, shown: str, size: str, max_bytes: int) -> ConfigError:
    return ConfigError(
        key, f"{what} {shown} is {size}, more than the limit of {max_bytes} bytes ({_size_text(max_bytes)})"
    )


def _check_regular(key: str, what: str, shown: str, st: os.stat_result, max_bytes: int) -> None:
    """Refuse anything but a regular file of at most ``max_bytes`` bytes."""
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(key, f"{what} {shown} is a {file_kind(st.st_mode)}, not a regular file")
    if st.st_size > max_bytes:
        raise _too_large(key, what, shown, f"{st.st_size} bytes", max_bytes)


def _read_at_most(fd: int, limit: int) -> bytes:
    """Read from ``fd`` until end of file or until ``limit`` bytes have been read."""
    chunks = bytearray()
    while len(chunks) < limit:
        chunk = os.read(fd, min(_READ_CHUNK_BYTES, limit - len(chunks)))
        if not chunk:
            break
        chunks += chunk
    return bytes(chunks)


def read_text(path: StrPath, key: str, *, what: str = "file", max_bytes: int = MAX_TEXT_BYTES) -> str:
    """Read a small UTF-8 text file given by the user, refusing anything dangerous.

    Parameters
    ----------
    path:
        The file to read.
    key:
        The option or configuration key that named the file (e.g. ``"--config"``); every
        error names it so the user knows which input to fix.
    what:
        What the file is supposed to be, for messages (e.g. ``"TOML file"``).
    max_bytes:
        Largest accepted size. At most ``max_bytes + 1`` bytes are read, so even a file
        that grows while it is read cannot exhaust memory.

    Returns
    -------
    str
        The text, with a leading UTF-8 byte-order mark removed (editors on Windows write
        one; it is not part of the content). Newlines are left as they are.

    Raises
    ------
    ConfigError
        If the file is missing or unreadable (the message carries the operating system's
        reason), is not a regular file (a FIFO, device, directory or socket), is larger
        than ``max_bytes`` or is not valid UTF-8 (the message names the byte offset and
        line). The message never contains the file's contents.
    """
    return _decode_utf8(read_bytes(path, key, what=what, max_bytes=max_bytes), key, what, show_path(path))


def read_bytes(path: StrPath, key: str, *, what: str = "file", max_bytes: int = MAX_TEXT_BYTES) -> bytes:
    """Read a file given by the user as bytes, with the checks of :func:`read_text` (no decoding).

    For binary inputs (a Parquet signal table): a regular file of at most ``max_bytes``,
    errors naming ``key`` and the operating system's reason, never the contents.
    """
    if max_bytes < 0:
        raise ValueError(f"max_bytes must be >= 0, got {max_bytes}")
    shown = show_path(path)
    if "\0" in os.fsdecode(os.fspath(path)):
        raise ConfigError(key, f"cannot read {what} {shown}: the path contains a NUL character")
    try:
        # Check before opening: open() of a FIFO blocks and reading /dev/zero never ends.
        _check_regular(key, what, shown, os.stat(path), max_bytes)
        fd = os.open(path, _OPEN_FLAGS)
        try:
            # Check again on the descriptor: the path may have been replaced since stat().
            _check_regular(key, what, shown, os.fstat(fd), max_bytes)
            data = _read_at_most(fd, max_bytes + 1)
        finally:
            os.close(fd)
    except OSError as exc:
        raise ConfigError(key, f"cannot read {what} {shown}: {os_reason(exc)}") from None
    if len(data) > max_bytes:
        raise _too_large(key, what, shown, "larger than its size when opened (it is growing)", max_bytes)
    return data


def _decode_utf8(data: bytes, key: str, what: str, shown: str) -> str:
    """Strictly decode ``data``; on failure name the offset and line, not the bytes."""
    start = len(_UTF8_BOM) if data.startswith(_UTF8_BOM) else 0
    try:
        return data[start:].decode("utf-8", errors="strict")
    except UnicodeDecodeError as exc:
        offset = start + exc.start
        line = data.count(b"\n", 0, offset) + 1
        raise ConfigError(
            key,
            f"{what} {shown} is not UTF-8 text: invalid byte at offset {offset} (line {line}); "
            "save it with UTF-8 encoding",
        ) from None


def is_number(text: str) -> bool:
    """Whether ``text`` parses as a float (a CSV cell; tells a header row from a data row)."""
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_csv_text(path: StrPath, key: str, max_bytes: int = MAX_CSV_BYTES) -> str:
    """Read a CSV file as text with the CSV size limit; see :func:`read_text`.

    Parameters
    ----------
    path:
        The CSV file.
    key:
        The option or configuration key that named the file.
    max_bytes:
        Largest accepted size, :data:`MAX_CSV_BYTES` unless given.

    Returns
    -------
    str
        The text. Pass it to :mod:`csv` through ``io.StringIO(text, newline="")`` so that
        quoted fields with embedded newlines keep them.
    """
    return read_text(path, key, what="CSV file", max_bytes=max_bytes)


def load_toml(path: StrPath, key: str) -> dict[str, Any]:
    """Read and parse a TOML file given by the user; see :func:`read_text` and :func:`loads_toml`.

    Parameters
    ----------
    path:
        The TOML file, at most :data:`MAX_TOML_BYTES` bytes.
    key:
        The option or configuration key that named the file.

    Returns
    -------
    dict
        The parsed table.

    Raises
    ------
    ConfigError
        If the file cannot be read safely or is not acceptable TOML.
    """
    text = read_text(path, key, what="TOML file", max_bytes=MAX_TOML_BYTES)
    return loads_toml(text, os.fsdecode(os.fspath(path)), key)


# -- guards against pathological TOML --------------------------------------------------------

# One part of a TOML key: a bare key, a basic string or a literal string. Possessive
# quantifiers keep every scan below linear in the text length.
_KEY_PART = r"""(?:[A-Za-z0-9_-]++|"(?:[^"\\\n]|\\.)*+"|'[^'\n]*+')"""
_KEY_SEP = r"[ \t]*+\.[ \t]*+"
_DEEP_KEY_RE = re.compile(
    # A dotted key of more than MAX_TOML_DEPTH parts. Strings and comments are consumed
    # whole by the alternatives below, so dots inside them are never counted, and bare
    # words are consumed whole so that a long word is not rescanned from every position.
    rf"(?P<deep>{_KEY_PART}(?:{_KEY_SEP}{_KEY_PART}){{{MAX_TOML_DEPTH},}}+)"
    r'|"""(?:[^"\\]|\\[\s\S]|"(?!""))*+"""'  # multi-line basic string
    r"|'''(?:[^']|'(?!''))*+'''"  # multi-line literal string
    r'|"(?:[^"\\\n]|\\.)*+"'  # basic string
    r"|'[^'\n]*+'"  # literal string
    r"|\#[^\n]*+"  # comment
    r"|[A-Za-z0-9_-]++"  # bare word or number
)


def _check_key_depth(text: str, origin: str, key: str) -> None:
    """Refuse dotted keys with more than :data:`MAX_TOML_DEPTH` parts, before tomllib sees them.

    :mod:`tomllib` builds a tuple of every prefix of a dotted key, so its time and memory
    grow with the square of the number of parts: a 1 MiB line ``a.a.a…= 1`` takes tens
    of GiB. This linear scan finds such keys first.
    """
    for match in _DEEP_KEY_RE.finditer(text):
        if match.group("deep") is not None:
            line = text.count("\n", 0, match.start()) + 1
            raise ConfigError(
                key,
                f"{origin}: nested too deeply: the key on line {line} has more than {MAX_TOML_DEPTH} "
                f"dotted parts (at most {MAX_TOML_DEPTH} levels of tables and arrays are allowed)",
            )


def _key_text(part: str | int) -> str:
    """One component of a dotted key path: bare if TOML allows, quoted otherwise; ``[i]`` for arrays."""
    if isinstance(part, int):
        return f"[{part}]"
    if part and re.fullmatch(r"[A-Za-z0-9_-]+", part):
        return part
    return '"' + part.encode("unicode_escape").decode("ascii").replace('"', '\\"') + '"'


def _dotted(path: tuple[str | int, ...]) -> str:
    """``("plant", "k", 0)`` -> ``"plant.k[0]"``."""
    out = ""
    for part in path:
        text = _key_text(part)
        out += text if (not out or isinstance(part, int)) else f".{text}"
    return out


def _check_values(data: dict[str, Any], origin: str, key: str) -> None:
    """Refuse nesting deeper than :data:`MAX_TOML_DEPTH` and integers outside 64 bits.

    Iterative, not recursive, so that the check cannot itself overflow the stack.
    """
    stack: list[tuple[tuple[str | int, ...], Any]] = [((), data)]
    given_by = f" (given by {key})" if key else ""
    while stack:
        path, value = stack.pop()
        if isinstance(value, dict | list):
            if len(path) >= MAX_TOML_DEPTH:
                shown = _dotted(path[:_SHOWN_KEY_PARTS])
                raise ConfigError(
                    key,
                    f"{origin}: nested too deeply under {shown}…: at most {MAX_TOML_DEPTH} levels "
                    "of tables and arrays are allowed",
                )
            items = value.items() if isinstance(value, dict) else enumerate(value)
            # Reversed so that the first offending value in file order is reported.
            stack.extend(((*path, k), v) for k, v in reversed(list(items)))
        elif isinstance(value, int) and not isinstance(value, bool) and not INT64_MIN <= value <= INT64_MAX:
            raise ConfigError(
                _dotted(path),
                f"integer out of range in {origin}{given_by}: integers must lie in the signed 64-bit range "
                f"{INT64_MIN} … {INT64_MAX}",
            )


def loads_toml(text: str, origin: str, key: str) -> dict[str, Any]:
    """Parse TOML text, turning every way it can fail into a one-line :class:`ConfigError`.

    Parameters
    ----------
    text:
        The TOML document.
    origin:
        Where the text came from (usually the file name), named in messages.
    key:
        The option or configuration key that named the file.

    Returns
    -------
    dict
        The parsed table. Every integer in it fits in a signed 64-bit integer and no
        table or array is nested more than :data:`MAX_TOML_DEPTH` levels deep.

    Raises
    ------
    ConfigError
        On malformed TOML (with tomllib's line and column), nesting deeper than
        :data:`MAX_TOML_DEPTH` levels (including what would make tomllib overflow the
        stack or take quadratic time) and integers outside the signed 64-bit range (the
        error is keyed by the dotted path of the value, e.g. ``plant.k``).
    """
    origin = show_path(origin)
    if text.startswith("\ufeff"):
        text = text[1:]
    _check_key_depth(text, origin, key)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        detail = str(exc).replace("\n", " ")
        if len(detail) > _MAX_TOML_DETAIL_CHARS:
            detail = detail[:_MAX_TOML_DETAIL_CHARS] + "…"
        raise ConfigError(key, f"{origin}: malformed TOML: {detail}") from None
    except RecursionError:
        raise ConfigError(
            key, f"{origin}: nested too deeply: at most {MAX_TOML_DEPTH} levels of tables and arrays are allowed"
        ) from None
    except ValueError as exc:  # e.g. an integer of more digits than int() converts
        reason = "an integer has too many digits" if "digits" in str(exc) else "a value cannot be converted"
        raise ConfigError(key, f"{origin}: malformed TOML: {reason}") from None
    _check_values(data, origin, key)
    return data
