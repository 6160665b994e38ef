"""Where compiled code is cached, who may have written it, and what its keys cover.

Two kinds of compiled code are cached on disk, both under one ehservo cache root
(``$EHSERVO_CACHE_DIR``, else ``$XDG_CACHE_HOME/ehservo`` = ``~/.cache/ehservo``, else, when that
cannot be created or written, ``$TMPDIR/ehservo-<uid>``):

- ``kernels/ehservo_kernel_<digest>.py``: the generated kernel modules
  (:func:`ehservo.sim.kernel.kernel_for`), with numba's index of their compiled functions in
  ``kernels/__pycache__``;
- ``numba/``: numba's index and object code of every function compiled with
  :func:`ehservo._jit.jit` (package functions under ``numba/ehservo-<version>-<checkout>/``,
  a user's own under ``numba/user/``), see :mod:`ehservo._jit`.

**Trust.** numba loads its index with :mod:`pickle` and a kernel is imported as Python, so a
directory someone else can write into is code execution as you. Every directory of the
chain, from the root down to the one a file is read from, is created 0700 and checked
before anything in it is read (:func:`secure_dir`): it must be owned by you and writable by
no one else, and the root's parents must not let anyone else rename it (owned by you or
root, not group/world-writable unless sticky, like ``/tmp``). A directory failing the check
is refused with a one-line :class:`CacheDirError`; there is no silent fallback from a refused
directory (that would let a planted ``~/.cache/ehservo`` push you into ``/tmp``), only from one
that cannot be created or written.

**Keys.** A cache key covers exactly the sources compiled into the code
(:func:`dependencies`):

- modules outside the package and outside the standard library and site-packages (a user's
  laws and plants, and whatever they import, recursively) count whole, at module
  granularity: the file, every object its globals name, every module its ``import``
  statements name;
- package functions count per function: the file a function is defined in, and
  recursively every compiled function, class and module attribute its code names (so
  editing ``analysis/metrics.py`` or a CLI help text changes no key), plus the values of the
  constants it names (numba freezes global constants into the code);
- library code (numpy, numba, the standard library) counts by the numba and Python version
  already in numba's index.

A kernel's file name is the digest of its text and of the dependencies of every component
it is generated for (:func:`kernel_digest`), so an edit anywhere in its closure gives a new
kernel and nothing else does.
"""

from __future__ import annotations

import ast
import contextlib
import functools
import hashlib
import inspect
import os
import pwd
import site
import stat
import sys
import sysconfig
import tempfile
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import CodeType, FunctionType, ModuleType
from typing import Any, Literal

from ehservo.errors import EhservoError

#: environment variable naming the cache root (default: the user cache)
CACHE_ENV = "EHSERVO_CACHE_DIR"
#: file-name prefix of generated kernel modules
KERNEL_PREFIX = "ehservo_kernel_"
#: bump when what a key covers changes (it is part of every digest)
KEY_FORMAT = 1

PACKAGE_ROOT = Path(__file__).resolve().parent.parent

Kind = Literal["package", "kernel", "library", "user"]


class CacheDirError(EhservoError):
    """A cache directory is not safe to load compiled code from (or cannot be created)."""


# --------------------------------------------------------------------------------------
# directories
# --------------------------------------------------------------------------------------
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


def _ancestor_reason(path: Path) -> str | None:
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
    reason = unsafe_reason(path) or _ancestor_reason(path)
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


# --------------------------------------------------------------------------------------
# what a key covers
# --------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=1)
def _library_roots() -> tuple[str, ...]:
    paths = {sysconfig.get_paths().get(k, "") for k in ("stdlib", "platstdlib", "purelib", "platlib")}
    with contextlib.suppress(AttributeError):
        paths.update(site.getsitepackages())
    with contextlib.suppress(AttributeError):
        paths.add(site.getusersitepackages())
    return tuple(sorted(os.path.realpath(p) + os.sep for p in paths if p))


def file_kind(path: str) -> Kind:
    """Whose a source file is: the package's, a generated kernel, a library's, or the user's."""
    real = os.path.realpath(path)
    if real.startswith(str(PACKAGE_ROOT) + os.sep):
        return "package"
    if os.path.basename(real).startswith(KERNEL_PREFIX):
        return "kernel"
    if real.startswith(_library_roots()):
        return "library"
    return "user"


def _module_file(module: ModuleType | None) -> str | None:
    f = getattr(module, "__file__", None)
    return f if isinstance(f, str) and f.endswith(".py") else None


def module_kind(name: str) -> Kind:
    """:func:`file_kind` of a module by name (built-in and file-less modules are library code)."""
    f = _module_file(sys.modules.get(name))
    return file_kind(f) if f else "library"


def _dispatcher_function(obj: Any) -> FunctionType | None:
    """The Python function of a numba dispatcher (duck-typed: no numba import here)."""
    f = getattr(obj, "py_func", None)
    return f if isinstance(f, FunctionType) and hasattr(obj, "signatures") else None


def _code_names(code: CodeType) -> set[str]:
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, CodeType):
            names |= _code_names(const)
    return names


_SIMPLE = (bool, int, float, complex, str, bytes, type(None))


def _frozen_value(value: Any) -> str | None:
    """A stable text of a constant numba would freeze into compiled code, or None."""
    if isinstance(value, _SIMPLE):
        return repr(value)
    if isinstance(value, tuple) and all(isinstance(v, _SIMPLE) for v in value):
        return repr(value)
    tobytes = getattr(value, "tobytes", None)
    if callable(tobytes) and hasattr(value, "dtype"):
        return f"array {value.dtype} {getattr(value, 'shape', ())} {hashlib.sha256(tobytes()).hexdigest()}"
    return None


@dataclass
class Dependencies:
    """The sources compiled code depends on: files, and constants frozen into it."""

    files: set[str] = field(default_factory=set)
    values: set[str] = field(default_factory=set)
    _seen: set[int] = field(default_factory=set, repr=False)

    def add(self, obj: Any) -> None:
        """Add ``obj``: a class, module, function or dispatcher (tuples and lists element-wise)."""
        if id(obj) in self._seen:
            return
        self._seen.add(id(obj))
        func = _dispatcher_function(obj)
        if func is not None:
            self._function(func)
        elif isinstance(obj, (staticmethod, classmethod)):
            self.add(obj.__func__)
        elif isinstance(obj, FunctionType):
            self._function(obj, compiled=False)
        elif isinstance(obj, ModuleType):
            self._module(obj)
        elif isinstance(obj, type):
            self._class(obj)
        elif isinstance(obj, (tuple, list)) and len(obj) <= 64:
            for item in obj:
                self.add(item)

    def _function(self, f: FunctionType, compiled: bool = True) -> None:
        kind = module_kind(f.__module__)
        if kind == "user":
            mod = sys.modules.get(f.__module__)
            if mod is not None:
                self._module(mod)
            else:  # a function whose module is gone (exec'd code): its file at least
                self.files.add(f.__code__.co_filename)
            return
        if not compiled:
            return  # interpreted package or library code is not compiled into anything
        self.files.add(f.__code__.co_filename)
        if kind == "kernel":
            return  # a kernel's file name already covers its closure
        names = _code_names(f.__code__)
        g = f.__globals__
        for name in sorted(names):
            if name in g:
                self._global(f"{f.__module__}.{name}", g[name], names, 0)
        for cell in f.__closure__ or ():
            with contextlib.suppress(ValueError):  # an empty cell
                self._global(f"{f.__qualname__}.<cell>", cell.cell_contents, names, 0)

    def _global(self, label: str, value: Any, names: set[str], depth: int) -> None:
        """A global that compiled code names: frozen if a constant, else followed.

        Attributes are followed by name (``valve.load_flow``, ``Cls.CONST``): ``names`` holds
        every name the code uses, so each attribute of a module or class that it could read.
        """
        frozen = _frozen_value(value)
        if frozen is not None:
            self.values.add(f"{label}={frozen}")
            return
        if isinstance(value, ModuleType | type):
            home = value if isinstance(value, ModuleType) else sys.modules.get(value.__module__)
            f = _module_file(home)
            kind = file_kind(f) if f else "library"
            if kind == "library":
                return
            if isinstance(value, type) or kind == "user":
                self.add(value)
            if depth < 4:
                space = vars(value)
                for a in sorted(names):
                    if a in space:
                        self._global(f"{label}.{a}", space[a], names, depth + 1)
            return
        self.add(value)

    def _module(self, m: ModuleType) -> None:
        f = _module_file(m)
        if f is None:
            return
        kind = file_kind(f)
        if kind in ("library", "kernel"):
            return
        if kind == "package":
            # a package module named as a whole (a user's ``import``): its compiled functions
            for v in list(vars(m).values()):
                if _dispatcher_function(v) is not None:
                    self.add(v)
            return
        # a user module counts whole: its file, everything it names, everything it imports
        self.files.add(f)
        for v in list(vars(m).values()):
            self.add(v)
        for name in _imported_modules(m, f):
            mod = sys.modules.get(name)
            if mod is not None:
                self.add(mod)

    def _class(self, c: type) -> None:
        kind = module_kind(c.__module__)
        if kind == "library":
            return
        home = sys.modules.get(c.__module__)
        if kind == "user" and home is not None:
            self._module(home)
        f = _module_file(home)
        if f:
            self.files.add(f)  # the definition (a NamedTuple's fields, a class constant)
        # compiled code reached through the class (a law's ``step``, a plant's ``derivatives``,
        # a nested Params class), along the MRO: a subclass may inherit them
        for klass in c.__mro__:
            if klass is object or module_kind(klass.__module__) == "library":
                continue
            for v in list(vars(klass).values()):
                if _dispatcher_function(v) is not None or isinstance(v, staticmethod | type):
                    self.add(v)

    def merge(self, other: Dependencies) -> None:
        self.files |= other.files
        self.values |= other.values


def _imported_modules(m: ModuleType, path: str) -> Iterator[str]:
    """Names of the modules a user module's ``import`` statements name (absolute or relative)."""
    try:
        tree = ast.parse(Path(path).read_bytes())
    except (OSError, SyntaxError, ValueError):
        return
    package = getattr(m, "__package__", None) or ""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".") if package else []
                parts = parts[: len(parts) - (node.level - 1)] if node.level > 1 else parts
                base = ".".join([*parts, *([node.module] if node.module else [])])
            if base:
                yield base
                for a in node.names:
                    yield f"{base}.{a.name}"


def dependencies(components: Iterable[Any]) -> Dependencies:
    """The dependencies of components: classes (a plant model, a law, an estimator), modules, functions."""
    deps = Dependencies()
    for c in components:
        deps.add(c)
    return deps


def dependency_files(*components: Any) -> tuple[str, ...]:
    """The source files compiled code of ``components`` depends on, sorted (``source_files()``)."""
    return tuple(sorted(dependencies(components).files))


@functools.lru_cache(maxsize=4096)
def _content_hash(path: str, mtime_ns: int, size: int) -> str:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return "missing"


def file_hash(path: str) -> str:
    """SHA-256 of a file's content (memoised while its mtime and size stay)."""
    try:
        st = os.stat(path)
    except OSError:
        return "missing"
    return _content_hash(path, st.st_mtime_ns, st.st_size)


def changed_since_import(path: str) -> bool:
    """Whether a source file differs from the one its compiled functions were imported from."""
    from ehservo._jit import loaded_stat

    loaded = loaded_stat(path)
    if loaded is None:
        return False
    try:
        st = os.stat(path)
    except OSError:
        return True
    return (st.st_mtime_ns, st.st_size) != loaded


def _display(path: str) -> str:
    """Package files by their place in the package (two identical checkouts share keys)."""
    real = os.path.realpath(path)
    if file_kind(real) == "package":
        return "ehservo/" + os.path.relpath(real, PACKAGE_ROOT)
    return real


def digest(deps: Dependencies, *extra: str) -> str:
    """SHA-256 over the dependencies' contents and ``extra`` text (sorted: order-independent)."""
    h = hashlib.sha256(f"ehservo-key {KEY_FORMAT}\n{sys.version}\n".encode())
    for e in extra:
        h.update(e.encode())
        h.update(b"\0")
    for f in sorted(deps.files, key=_display):
        # a file edited after its code was imported describes code this process does not have:
        # a key no other process computes (an orphan entry), never the edited file's key
        content = f"edited after import, process {os.getpid()}" if changed_since_import(f) else file_hash(f)
        h.update(f"{_display(f)}\0{content}\n".encode())
    for v in sorted(deps.values):
        h.update(v.encode())
        h.update(b"\n")
    return h.hexdigest()


def _text_imports(text: str) -> list[Any]:
    """The objects a generated module's ``from X import Y`` lines name (X already imported)."""
    out: list[Any] = []
    for node in ast.parse(text).body:
        if isinstance(node, ast.ImportFrom) and node.module and not node.level:
            mod = sys.modules.get(node.module)
            if mod is None:
                with contextlib.suppress(ImportError):
                    mod = __import__(node.module, fromlist=["_"])
            for a in node.names:
                if mod is not None and hasattr(mod, a.name):
                    out.append(getattr(mod, a.name))
    return out


def kernel_digest(text: str, components: Iterable[Any]) -> str:
    """The key of a generated kernel: its text and the dependencies of its components.

    ``components`` are the classes (or modules) the kernel is generated for; a component's
    own ``source_files()`` is added if it has one, so a component can name extra files. The
    objects the text imports are walked too, so a new kind of component imported by the
    generated text is covered even before it is passed here.
    """
    components = list(components)
    deps = dependencies([*components, *_text_imports(text)])
    for c in components:
        files = getattr(c, "source_files", None)
        if callable(files):
            deps.files.update(f for f in files() if f)
    import numba

    return digest(deps, text, f"numba {numba.__version__}")[:20]


# --------------------------------------------------------------------------------------
# numba's cache of ehservo-compiled functions (used by ehservo._jit)
# --------------------------------------------------------------------------------------
def _package_tag() -> str:
    from ehservo import __version__

    return f"ehservo-{__version__}-{hashlib.sha256(str(PACKAGE_ROOT).encode()).hexdigest()[:10]}"


def function_location(py_func: FunctionType) -> tuple[Path, str] | None:
    """(checked directory, source stamp) of numba's cache of one compiled function, or None.

    The stamp is the digest of what the function was compiled from: a package function's
    own closure, a user function's module closure, a kernel's content (its name covers the
    rest). None for functions without a source file (``python -c``, a notebook cell).
    """
    try:
        source = inspect.getfile(py_func)
    except TypeError:
        return None
    if not source.endswith(".py") or not os.path.isfile(source):
        return None
    kind = file_kind(source)
    if kind == "kernel":
        return secure_dir(kernel_dir() / "__pycache__", "kernel cache directory"), f"kernel {file_hash(source)}"
    deps = Dependencies()
    if kind == "package":
        rel = Path(os.path.relpath(os.path.realpath(source), PACKAGE_ROOT)).parent
        where = numba_dir() / _package_tag() / rel
        deps.add(py_func)
    else:
        parent = os.path.dirname(os.path.realpath(source))
        tag = hashlib.sha256(parent.encode()).hexdigest()[:16]
        where = numba_dir() / "user" / f"{os.path.basename(parent)}_{tag}"
        mod = sys.modules.get(py_func.__module__)
        deps.add(mod if mod is not None else py_func)
        deps.files.add(source)
    if any(changed_since_import(f) for f in deps.files):
        return None  # the code in memory is older than its file: compiled here, not cached
    return secure_dir(where, "numba cache directory"), digest(deps)


def foreign_modules(modules: Iterable[str]) -> list[str]:
    """The modules of ``modules`` that a process without the user's code may not be able to import."""
    return sorted({m for m in modules if module_kind(m) in ("user", "kernel") or m == "__main__"})


# --------------------------------------------------------------------------------------
# inventory and clearing (``ehservo cache info|clear``)
# --------------------------------------------------------------------------------------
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


def existing_root() -> tuple[Path, str, str | None] | None:
    """(root, what it is, why it is refused or None) of the root in use, without creating anything.

    None when no candidate exists yet (nothing has been compiled).
    """
    for path, what in root_candidates():
        if os.path.lexists(path):
            return path, what, unsafe_reason(path) or _ancestor_reason(path)
    return None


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
