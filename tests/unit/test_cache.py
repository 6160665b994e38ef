"""The compiled-code cache (``ehservo.cache``, ``ehservo._jit``): what keys cover, who may write it.

Oracles:

- keys: a user law's closure holds the helper modules it reaches (transitively, through
  ``import`` and through the objects its globals name) and nothing else of the user's; the
  closure of every registered plant and law holds no analysis, CLI, figure, study or
  dashboard file (so editing a metric or a help text cannot change a kernel's name); a
  digest follows a dependency's content, not its modification time;
- directories: created 0700; refused, with one line naming the reason, when writable by
  group or others, owned by another user, reached through another user's symbolic link or
  under a parent others can write without the sticky bit; the fallback in the temporary
  directory only when the user cache cannot be created, and checked the same way;
- nothing unpickled from a refused directory: an index planted where numba would read it
  runs its payload from a checked directory (the control) and not from a refused one;
- a package function stores no specialisation for a user's type; a damaged index is a miss;
- ``ehservo cache info|clear``.
"""

from __future__ import annotations

import os
import pickle
import pwd
import stat
import sys
import tempfile
import textwrap
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from ehservo.cache import dirs, inventory, keys

PKG = Path(keys.__file__).resolve().parents[1]


@pytest.fixture
def root(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """A private cache root for this test (and the memo of the root in use reset around it)."""
    r = tmp_path / "cache"
    monkeypatch.setenv(dirs.CACHE_ENV, str(r))
    dirs._root_for.cache_clear()
    yield r
    dirs._root_for.cache_clear()


def _nobody() -> int:
    if os.geteuid() != 0:
        pytest.skip("changing a directory's owner needs root")
    return pwd.getpwnam("nobody").pw_uid


def _import_fresh(directory: Path, names: list[str]) -> dict[str, Any]:
    sys.path.insert(0, str(directory))
    try:
        for n in names:
            sys.modules.pop(n, None)
        return {n: __import__(n) for n in names}
    finally:
        sys.path.remove(str(directory))


@pytest.fixture
def user_modules(tmp_path: Path) -> Iterator[Path]:
    """mylaws -> myhelpers -> mydeep (a constant), plus an unrelated module in the same directory."""
    d = tmp_path / "user"
    d.mkdir()
    (d / "mydeep.py").write_text("K = 2.0\n", encoding="utf-8")
    (d / "myhelpers.py").write_text(textwrap.dedent("""
        from ehservo._jit import jit
        from mydeep import K

        @jit
        def gain(x):
            return K * x
    """), encoding="utf-8")
    (d / "mylaws.py").write_text(textwrap.dedent("""
        from typing import NamedTuple
        from ehservo._jit import jit
        from ehservo.control.base import Law
        import myhelpers

        class P(NamedTuple):
            level: float

        @jit
        def step(p, state, m, sig):
            return myhelpers.gain(p.level)

        class Const(Law):
            name = "const"
            step = step
    """), encoding="utf-8")
    (d / "unrelated.py").write_text("X = 1\n", encoding="utf-8")
    yield d
    for n in ("mylaws", "myhelpers", "mydeep", "unrelated"):
        sys.modules.pop(n, None)


# --------------------------------------------------------------------------------------
# keys
# --------------------------------------------------------------------------------------
def test_a_user_laws_closure_holds_its_helpers_transitively(user_modules: Path) -> None:
    mods = _import_fresh(user_modules, ["unrelated", "mylaws"])
    files = {Path(f).name for f in mods["mylaws"].Const.source_files()}
    assert {"mylaws.py", "myhelpers.py", "mydeep.py"} <= files
    assert "unrelated.py" not in files
    # the package functions it reaches count too: the law's base class file (its definition)
    assert any(f.endswith(os.path.join("control", "base.py")) for f in mods["mylaws"].Const.source_files())


def test_editing_a_helper_two_modules_away_changes_the_kernel_key(user_modules: Path) -> None:
    mods = _import_fresh(user_modules, ["mylaws"])
    law = mods["mylaws"].Const
    before = keys.kernel_digest("A = 1", [law])
    assert keys.kernel_digest("A = 1", [law]) == before  # deterministic
    (user_modules / "mydeep.py").write_text("K = 3.0   # edited\n", encoding="utf-8")
    assert keys.kernel_digest("A = 1", [law]) != before
    assert keys.kernel_digest("A = 2", [law]) != keys.kernel_digest("A = 1", [law])


def test_a_digest_follows_content_not_modification_time(user_modules: Path) -> None:
    mods = _import_fresh(user_modules, ["mylaws"])
    law = mods["mylaws"].Const
    before = keys.kernel_digest("A = 1", [law])
    helper = user_modules / "myhelpers.py"
    st = helper.stat()
    os.utime(helper, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    keys._LOADED.pop(os.path.realpath(helper))  # as a new process, importing the touched file, records it
    assert keys.kernel_digest("A = 1", [law]) == before


def test_a_file_edited_after_import_never_stamps_the_older_code(user_modules: Path, root: Path) -> None:
    """A long-running process has the old code in memory: neither its kernel nor its functions
    may be keyed by the edited file (another process would then load the old code for it)."""
    mods = _import_fresh(user_modules, ["mylaws"])
    law = mods["mylaws"].Const
    gain = mods["mylaws"].myhelpers.gain
    assert keys.function_location(gain.py_func) is not None
    helper = user_modules / "myhelpers.py"
    helper.write_text(helper.read_text(encoding="utf-8").replace("K * x", "K * x + 1.0"), encoding="utf-8")
    in_old_process = keys.kernel_digest("A = 1", [law])
    assert keys.function_location(gain.py_func) is None  # compiled, not cached
    keys._LOADED.pop(os.path.realpath(helper))  # a new process imports the edited file
    assert keys.kernel_digest("A = 1", [law]) != in_old_process


NOT_COMPILED = ("analysis", "cli", "figures", "study", "dashboard", "scenario", "export", "config")
#: compiled code inside those packages: none (the in-kernel judging's compiled half is sim/judge.py,
#: part of every kernel by design; metrics.py and diagnostics.py, which plan its windows, stay out)
COMPILED_THERE: set[str] = set()


def test_no_registered_plant_or_law_depends_on_metrics_cli_or_help_files() -> None:
    """Editing a metric, a CLI command or a help text can change no kernel's name."""
    from ehservo.control.base import LAWS
    from ehservo.control.smc import SMC
    from ehservo.plant.base import PLANTS
    from ehservo.plant.symmetric import Symmetric
    from ehservo.sim.integrators import RK4
    from ehservo.sim.kernel import generate_source

    parts: list[Any] = [PLANTS.get(n, "plant.model") for n in PLANTS.names()]
    parts += [LAWS.get(n, "controller.laws") for n in LAWS.names()]
    # and whatever a generated kernel imports besides them (the sensor stage, estimators, ...)
    parts += [o for o in keys._text_imports(generate_source(Symmetric, (SMC,), RK4))
              if isinstance(o, type) or hasattr(o, "py_func")]  # not the decorators, not numpy
    parts = [p for p in parts if p.__module__.startswith("ehservo.")]  # not the test modules' own registrations
    assert len(parts) > 10
    for part in parts:
        files = keys.dependencies([part]).files
        assert files, part
        rel = {os.path.relpath(f, PKG) for f in files}
        assert not [f for f in rel - COMPILED_THERE if f.split(os.sep)[0] in NOT_COMPILED], (part, rel)
        assert all(not f.startswith("..") for f in rel), (part, rel)  # no file outside the package


def test_package_closure_is_per_function() -> None:
    from ehservo.control.fuzzy_pi import FuzzyPI
    from ehservo.plant.symmetric import Symmetric

    rel = {os.path.relpath(f, PKG) for f in keys.dependency_files(Symmetric)}
    assert {"plant/symmetric.py", "plant/valve.py", "plant/cylinder.py", "plant/friction.py"} <= rel
    assert "plant/single_rod.py" not in rel  # a sibling model it does not call
    deps = keys.dependencies([FuzzyPI])
    assert any(f.endswith(os.path.join("fuzzy", "inference.py")) for f in deps.files)
    # constants imported from another module are frozen into the code: their values are keyed
    assert any(v.startswith("ehservo.fuzzy.inference.") for v in deps.values)


# --------------------------------------------------------------------------------------
# directories
# --------------------------------------------------------------------------------------
def test_directories_are_created_0700(root: Path) -> None:
    for d in (dirs.cache_root(), dirs.kernel_dir(), dirs.numba_dir()):
        assert stat.S_IMODE(d.stat().st_mode) == 0o700, d
    assert dirs.cache_root() == root


def _shared_group() -> int:
    import grp

    for name in ("users", "nogroup", "staff"):
        try:
            return grp.getgrnam(name).gr_gid
        except KeyError:
            continue
    pytest.skip("no shared group to test with")


@pytest.mark.parametrize("mode", [0o777, 0o770, 0o722])
def test_a_root_others_can_write_is_refused(root: Path, mode: int) -> None:
    root.mkdir(mode=0o700)
    if mode & 0o020:
        os.chown(root, -1, _shared_group())  # a group others belong to
    root.chmod(mode)
    with pytest.raises(dirs.CacheDirError) as err:
        dirs.kernel_dir()
    msg = str(err.value)
    assert "\n" not in msg and f"{mode:04o}" in msg and str(root) in msg


def test_group_writable_is_accepted_when_the_group_is_the_owners_own(root: Path) -> None:
    """umask 002 on a user-private-group system: writable by a group of one is writable by you only."""
    me = pwd.getpwuid(os.geteuid())
    import grp

    group = grp.getgrgid(me.pw_gid)
    if group.gr_name != me.pw_name or set(group.gr_mem) - {me.pw_name}:
        pytest.skip("this user has no private group")
    root.mkdir(mode=0o700)
    os.chown(root, -1, me.pw_gid)
    root.chmod(0o775)
    assert dirs.cache_root() == root


def test_a_root_owned_by_another_user_is_refused(root: Path) -> None:
    root.mkdir(mode=0o700)
    os.chown(root, _nobody(), -1)
    with pytest.raises(dirs.CacheDirError, match="owned by nobody"):
        dirs.cache_root()


def test_a_subdirectory_planted_inside_is_refused(root: Path) -> None:
    (root / "numba").mkdir(parents=True, mode=0o700)
    root.chmod(0o700)
    (root / "numba").chmod(0o777)
    with pytest.raises(dirs.CacheDirError, match="numba"):
        dirs.numba_dir()


def test_another_users_symbolic_link_is_refused(root: Path, tmp_path: Path) -> None:
    target = tmp_path / "target"
    target.mkdir(mode=0o700)
    os.symlink(target, root)
    os.lchown(root, _nobody(), -1)
    with pytest.raises(dirs.CacheDirError, match="symbolic link"):
        dirs.cache_root()


def test_a_parent_others_can_write_without_sticky_bit_is_refused(tmp_path: Path,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    monkeypatch.setenv(dirs.CACHE_ENV, str(shared / "cache"))
    dirs._root_for.cache_clear()
    with pytest.raises(dirs.CacheDirError, match="sticky"):
        dirs.cache_root()
    shared.chmod(0o1777)  # like /tmp: others cannot rename what is yours
    dirs._root_for.cache_clear()
    assert dirs.cache_root() == shared / "cache"
    dirs._root_for.cache_clear()


@pytest.fixture
def no_user_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """No EHSERVO_CACHE_DIR, a user cache that cannot be created, TMPDIR in tmp_path."""
    monkeypatch.delenv(dirs.CACHE_ENV, raising=False)
    blocker = tmp_path / "not-a-directory"
    blocker.write_text("", encoding="utf-8")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    dirs._root_for.cache_clear()
    yield tmp / f"ehservo-{os.geteuid()}"
    dirs._root_for.cache_clear()


def test_fallback_is_used_only_when_the_user_cache_cannot_be_made(no_user_cache: Path) -> None:
    assert dirs.cache_root() == no_user_cache
    assert stat.S_IMODE(no_user_cache.stat().st_mode) == 0o700


def test_a_planted_fallback_is_refused(no_user_cache: Path) -> None:
    no_user_cache.mkdir()
    no_user_cache.chmod(0o777)
    with pytest.raises(dirs.CacheDirError, match="fallback"):
        dirs.cache_root()
    no_user_cache.chmod(0o700)
    os.chown(no_user_cache, _nobody(), -1)
    dirs._root_for.cache_clear()
    with pytest.raises(dirs.CacheDirError, match="owned by nobody"):
        dirs.cache_root()


def test_an_unsafe_user_cache_does_not_fall_back(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A planted ~/.cache/ehservo must not push us into /tmp: it is refused."""
    monkeypatch.delenv(dirs.CACHE_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    (tmp_path / "ehservo").mkdir()
    (tmp_path / "ehservo").chmod(0o777)
    dirs._root_for.cache_clear()
    with pytest.raises(dirs.CacheDirError, match="writable by others"):
        dirs.cache_root()
    dirs._root_for.cache_clear()


# --------------------------------------------------------------------------------------
# nothing unpickled from a refused directory; no user types in the package's cache
# --------------------------------------------------------------------------------------
class _Payload:
    """Unpickling this creates ``marker``: evidence that a planted index was read."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[Any, ...]:
        return (os.mkdir, (str(self.marker),))


def _fresh_load_flow() -> Any:
    """A new dispatcher of ``valve.load_flow`` (its own, not yet located cache)."""
    from ehservo._jit import jit
    from ehservo.plant import valve

    return jit(getattr(valve.load_flow, "py_func"))  # noqa: B009 - py_func exists only when compiled


def _index_path(root: Path, func: Any) -> Path:
    rel = Path(os.path.relpath(func.py_func.__code__.co_filename, PKG)).parent
    name = f"valve.load_flow-{func.py_func.__code__.co_firstlineno}.py{sys.version_info[0]}{sys.version_info[1]}.nbi"
    return root / "numba" / keys._package_tag() / rel / name


@pytest.mark.parametrize("safe", [True, False])
def test_a_planted_index_is_read_only_from_a_checked_directory(root: Path, tmp_path: Path, safe: bool) -> None:
    from ehservo.plant.symmetric import SymmetricParams

    func = _fresh_load_flow()
    index = _index_path(root, func)
    index.parent.mkdir(parents=True)
    for d in (index.parent, *index.parent.parents):
        if d == root.parent:
            break
        d.chmod(0o700)
    marker = tmp_path / "payload-ran"
    index.write_bytes(pickle.dumps(_Payload(marker)))
    if not safe:
        root.chmod(0o777)  # the planted case: someone else could have written the index
    p = SymmetricParams.default().vector()
    assert func(1e-4, 0.0, p) == pytest.approx(func.py_func(1e-4, 0.0, p), rel=1e-15)
    # the control shows the plant is where numba reads; the check is what keeps it from running
    assert marker.exists() is safe


def test_a_user_type_is_compiled_but_not_stored_with_the_package(root: Path, tmp_path: Path) -> None:
    from ehservo.plant.symmetric import SymmetricParams

    d = tmp_path / "userplant"
    d.mkdir()
    (d / "myvec.py").write_text(textwrap.dedent("""
        from ehservo.plant.base import make_vector  # as a user plant makes its parameter vector
        from ehservo.plant.symmetric import GROUPS
        MyVector = make_vector("MyVector", GROUPS, __name__)
    """), encoding="utf-8")
    try:
        myvec = _import_fresh(d, ["myvec"])["myvec"]
        func = _fresh_load_flow()
        p = SymmetricParams.default().vector()
        mine = myvec.MyVector(*p)
        assert func(1e-4, 0.0, mine) == func(1e-4, 0.0, p)  # both compiled and equal
        assert len(func.signatures) == 2
        index = _index_path(root, func)
        blobs = b"".join(f.read_bytes() for f in index.parent.iterdir())
        assert b"myvec" not in blobs  # no file of the package's cache names the user's module
        assert b"SymmetricVector" in blobs  # while the package's own type is stored
    finally:
        sys.modules.pop("myvec", None)


def test_a_damaged_index_is_a_miss_and_is_replaced(root: Path) -> None:
    from ehservo.plant.symmetric import SymmetricParams

    func = _fresh_load_flow()
    index = _index_path(root, func)
    index.parent.mkdir(parents=True, mode=0o700)
    index.write_bytes(b"\x80\x04not a pickle at all")
    p = SymmetricParams.default().vector()
    assert func(1e-4, 0.0, p) == func.py_func(1e-4, 0.0, p)
    again = _fresh_load_flow()
    assert again(1e-4, 0.0, p) == func(1e-4, 0.0, p)
    assert sum(again.stats.cache_hits.values()) == 1  # the replaced index serves the next process


# --------------------------------------------------------------------------------------
# ehservo cache info|clear
# --------------------------------------------------------------------------------------
def _fill(root: Path) -> None:
    (root / "kernels" / "__pycache__").mkdir(parents=True)
    (root / "numba" / "ehservo-x" / "plant").mkdir(parents=True)
    for d in (root, root / "kernels", root / "kernels" / "__pycache__", root / "numba", root / "numba" / "ehservo-x",
              root / "numba" / "ehservo-x" / "plant"):
        d.chmod(0o700)
    (root / "kernels" / "ehservo_kernel_abc.py").write_text("# kernel\n", encoding="utf-8")
    (root / "kernels" / "__pycache__" / "ehservo_kernel_abc.run-9.py311.nbi").write_bytes(b"i")
    (root / "kernels" / "__pycache__" / "ehservo_kernel_abc.run-9.py311.1.nbc").write_bytes(b"c" * 100)
    (root / "numba" / "ehservo-x" / "plant" / "valve.f-1.py311.nbi").write_bytes(b"i")
    (root / "numba" / "ehservo-x" / "plant" / "valve.f-1.py311.1.nbc").write_bytes(b"c" * 50)
    (root / "notes.txt").write_text("mine\n", encoding="utf-8")
    (root / "kernels" / "mine.py").write_text("x = 1\n", encoding="utf-8")


def test_cache_info_counts_and_clear_removes_only_ehservos_files(root: Path, capsys: pytest.CaptureFixture[str],
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    from ehservo.cli import main

    monkeypatch.setattr(inventory, "legacy_files", lambda: ())  # leave the checkout's own files alone
    assert main(["cache", "info"]) == 0
    assert "no ehservo cache yet" in capsys.readouterr().out
    assert not root.exists()  # info creates nothing
    root.mkdir(mode=0o700)
    _fill(root)
    assert main(["cache", "info"]) == 0
    out = capsys.readouterr().out
    assert str(root) in out
    assert "1 kernels, 1 compiled entries" in out and "1 compiled functions, 1 compiled entries" in out
    assert main(["cache", "clear"]) == 0
    assert "removed 5 files" in capsys.readouterr().out
    left = sorted(str(p.relative_to(root)) for p in root.rglob("*"))
    assert left == ["kernels", "kernels/mine.py", "notes.txt"]


def test_cache_commands_refuse_a_planted_root(root: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from ehservo.cli import main

    root.mkdir(mode=0o700)
    _fill(root)
    root.chmod(0o777)
    for action in ("info", "clear"):
        assert main(["cache", action]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "refusing" in err and "0777" in err
    assert (root / "kernels" / "ehservo_kernel_abc.py").exists()  # nothing removed
