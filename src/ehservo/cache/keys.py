"""What a cache key covers: the sources compiled code depends on, their digest, and where numba
caches one compiled function.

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
import site
import sys
import sysconfig
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import CodeType, FunctionType, ModuleType
from typing import Any, Literal

from ehservo.cache.dirs import KERNEL_PREFIX, kernel_dir, numba_dir, secure_dir

#: bump when what a key covers changes (it is part of every digest)
KEY_FORMAT = 1

PACKAGE_ROOT = Path(__file__).resolve().parent.parent

Kind = Literal["package", "kernel", "library", "user"]

#: (mtime_ns, size) of each source file when its first compiled function was defined, i.e. when
#: the module was being imported: the stamp is computed later, from the file, so a file edited in
#: between (a long-running process) must not stamp the older code that is in memory
_LOADED: dict[str, tuple[int, int]] = {}


def record_import(source: str) -> None:
    """Record ``source``'s (mtime_ns, size) the first time code compiled from it is defined."""
    source = os.path.realpath(source)
    if source not in _LOADED:
        st = os.stat(source)
        _LOADED[source] = (st.st_mtime_ns, st.st_size)


def loaded_stat(path: str) -> tuple[int, int] | None:
    """(mtime_ns, size) of ``path`` when the code compiled from it was imported, if recorded."""
    return _LOADED.get(os.path.realpath(path))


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
