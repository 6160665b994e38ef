"""What ``ehservo cache info|clear`` shows and removes: only the files ehservo made in its root."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path

from ehservo.cache.dirs import KERNEL_PREFIX
from ehservo.cache.keys import PACKAGE_ROOT

#: the files ehservo makes in its cache root: (directory, glob) relative to the root
OWN_FILES = (
    ("kernels", f"{KERNEL_PREFIX}*.py"),
    ("kernels", f".{KERNEL_PREFIX}*.tmp"),
    ("kernels/__pycache__", f"{KERNEL_PREFIX}*"),
    ("numba", "**/*.nbi"),
    ("numba", "**/*.nbc"),
    ("numba", "**/*.tmp.*"),
)


@dataclass(frozen=True)
class Area:
    """One part of the cache: its directory and what ehservo made in it."""

    name: str
    path: Path
    files: tuple[Path, ...]

    @property
    def size(self) -> int:
        total = 0
        for f in self.files:
            with contextlib.suppress(OSError):
                total += f.stat().st_size
        return total

    def count(self, suffix: str) -> int:
        return sum(1 for f in self.files if f.name.endswith(suffix))


def _own_files(root: Path, directory: str) -> tuple[Path, ...]:
    out: set[Path] = set()
    for d, pattern in OWN_FILES:
        if d == directory:
            out.update(p for p in (root / d).glob(pattern) if p.is_file() and not p.is_symlink())
    return tuple(sorted(out))


def legacy_files() -> tuple[Path, ...]:
    """numba files of older ehservo releases, in the package's own ``__pycache__`` directories."""
    return tuple(sorted(p for pattern in ("*.nbi", "*.nbc") for p in PACKAGE_ROOT.glob(f"**/__pycache__/{pattern}")))


def inventory(root: Path) -> list[Area]:
    """The parts of a (checked) cache root and the files ehservo made in each."""
    kernels = _own_files(root, "kernels") + _own_files(root, "kernels/__pycache__")
    return [
        Area("kernels", root / "kernels", kernels),
        Area("numba", root / "numba", _own_files(root, "numba")),
        Area("legacy", PACKAGE_ROOT, legacy_files()),
    ]


def clear(root: Path) -> tuple[int, int]:
    """Remove what ehservo made under a checked root (and legacy package caches): (files, bytes).

    Only files matching :data:`OWN_FILES` are removed, then directories left empty; anything
    else a user keeps there stays. A process that has a kernel loaded keeps running: numba
    only reads these files when it loads or stores a function.
    """
    n = size = 0
    for area in inventory(root):
        for f in area.files:
            with contextlib.suppress(OSError):
                st = f.stat()
                f.unlink()
                n += 1
                size += st.st_size
    for top in (root / "kernels", root / "numba"):
        if not top.is_dir():
            continue
        for d in sorted((p for p in top.glob("**/") if p.is_dir()), key=lambda p: -len(p.parts)):
            with contextlib.suppress(OSError):
                d.rmdir()  # only if empty
    return n, size
