"""``ehservo cache info|clear``: where compiled code is cached, how much of it, and removing it.

``info`` prints the cache root in use (``$EHSERVO_CACHE_DIR``, ``~/.cache/ehservo`` or the
per-user fallback in the temporary directory) and, per part, its directory, size and number
of entries: generated kernels and their compiled entries, numba's indexes (one per compiled
function) and compiled entries, and numba files left in the package's own ``__pycache__`` by
older releases. It creates nothing. A root that fails the ownership and permission check
(see :mod:`ehservo.cache`) is reported with the reason and exit status 2.

``clear`` removes only the files ehservo made there (kernel modules, numba's ``.nbi``/``.nbc``
files, stray temporary files), then the directories left empty; it refuses a root that
fails the check. Everything is rebuilt on the next run (the first runs compile again).
"""

from __future__ import annotations

import argparse
from typing import Any

from ehservo.cli import codes


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "cache",
        help="show or clear the cache of compiled kernels and functions",
        description="Show (info) or remove (clear) the compiled code ehservo caches: generated kernels and numba's "
        "compiled functions under $EHSERVO_CACHE_DIR, else ~/.cache/ehservo. clear removes only files ehservo made.",
    )
    p.add_argument("action", choices=("info", "clear"), help="info: directories, sizes, entries; clear: remove them")
    p.set_defaults(func=run)


def _size(n: int) -> str:
    for unit, scale in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n} B"


def run(args: argparse.Namespace) -> int:
    from ehservo.cache.dirs import existing_root, refusal
    from ehservo.cache.inventory import clear, inventory

    found = existing_root()
    if found is None:
        print("no ehservo cache yet (nothing has been compiled); it will be created at the first run")
        return codes.OK
    root, what, refused = found
    if refused:
        raise refusal(what, refused)
    if args.action == "clear":
        n, size = clear(root)
        print(f"removed {n} files ({_size(size)}) from {root} and the package's legacy caches")
        return codes.OK
    print(f"cache root: {root} ({what})")
    for area in inventory(root):
        if area.name == "kernels":
            detail = f"{area.count('.py')} kernels, {area.count('.nbc')} compiled entries"
        elif area.name == "numba":
            detail = f"{area.count('.nbi')} compiled functions, {area.count('.nbc')} compiled entries"
        else:
            if not area.files:
                continue
            detail = f"{len(area.files)} numba files of older releases in its __pycache__ (removed by clear)"
        print(f"{area.name + ':':9} {area.path}  {_size(area.size)}, {detail}")
    return codes.OK
