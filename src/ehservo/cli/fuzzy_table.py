"""``ehservo fuzzy-table --n N --out FILE``: the paper's fuzzy PI map Δu(E, CE) as a CSV lookup table."""

from __future__ import annotations

import argparse
import io
from pathlib import Path
from typing import Any

import numpy as np

from ehservo.cli import codes

#: default grid points per axis
DEFAULT_N = 21
#: fewest grid points per axis (the two corners)
MIN_N = 2
#: most grid points per axis: 2001² rows are a 240 MB CSV and ~10 s; beyond that a CSV
#: lookup table is the wrong tool (use ehservo.fuzzy.fuzzy_table from Python)
MAX_N = 2001
#: longest file name (bytes) accepted for --out (NAME_MAX of common file systems)
NAME_MAX = 255


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "fuzzy-table",
        help="write the paper's fuzzy PI map du(E, CE) as a CSV lookup table",
        description="Write the paper's fuzzy PI map du(E, CE) on an n x n grid over [-1, 1]^2 as CSV "
        "(columns E, CE, du; du before the output scaling N_du).",
    )
    p.add_argument("--n", type=int, default=DEFAULT_N,
                   help=f"grid points per axis over [-1, 1], {MIN_N}..{MAX_N} (default {DEFAULT_N})")
    p.add_argument("--out", required=True, metavar="FILE", help="output CSV file")
    p.set_defaults(func=run)


def table_text(n: int) -> str:
    """The CSV text (header ``E,CE,du``, 17 significant digits: round-trip exact)."""
    from ehservo.fuzzy import fuzzy_table

    e, ce, du = fuzzy_table(n)
    buf = io.StringIO()
    np.savetxt(buf, np.column_stack([e.ravel(), ce.ravel(), du.ravel()]), delimiter=",", fmt="%.17g",
               header="E,CE,du", comments="")
    return buf.getvalue()


def check_target(out: str) -> Path:
    """The CSV file to write: a new file or an existing regular one, with a name the file system allows."""
    import errno
    import os
    import stat

    from ehservo.config.files import file_kind, os_reason, show_path
    from ehservo.errors import ConfigError

    target = Path(out)
    if out == "" or target.name in ("", ".", ".."):
        raise ConfigError("--out", f"must name a file, got {out!r}")
    shown = show_path(out)
    if len(os.fsencode(target.name)) > NAME_MAX:
        raise ConfigError("--out", f"cannot write {shown}: {os.strerror(errno.ENAMETOOLONG)} (the file name has "
                          f"{len(os.fsencode(target.name))} bytes; at most {NAME_MAX} are allowed)")
    try:
        st = os.lstat(target)
    except FileNotFoundError:
        return target
    except OSError as exc:
        raise ConfigError("--out", f"cannot write {shown}: {os_reason(exc)}") from None
    if stat.S_ISDIR(st.st_mode):
        raise ConfigError("--out", f"{shown} is a directory; give the CSV file to write")
    if not stat.S_ISREG(st.st_mode):
        # replacing it would destroy a device (/dev/null), a FIFO or a link with a regular file
        raise ConfigError("--out", f"{shown} is a {file_kind(st.st_mode)}, not a regular file; give the CSV file "
                          "to write")
    return target


def run(args: argparse.Namespace) -> int:
    from ehservo.errors import ConfigError
    from ehservo.outputs import atomic_write_bytes
    from ehservo.study.directories import output_directory

    n = args.n
    if not MIN_N <= n <= MAX_N:
        raise ConfigError("--n", f"grid size must be an integer in [{MIN_N}, {MAX_N}], got {n}")
    target = check_target(args.out)
    with output_directory(target.parent, key="--out"):
        atomic_write_bytes(target, table_text(n).encode("utf-8"), key="--out")
    print(f"wrote {target} ({n}x{n} grid of the paper's fuzzy PI map)")
    return codes.OK
