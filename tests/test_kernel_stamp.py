"""The kernel's numba cache is dropped when any kernel source changes (pwlsim.kernel._stamp).

numba's cache=True checks only the cached function's own file: a caller compiled
against an old callee module is loaded stale. The stamp mechanism hashes the
kernel's numba modules together and deletes their cache files on a change.
"""

import os
import subprocess
import sys
import textwrap

import pytest

import pwlsim.kernel._stamp as S


def _write(path, text):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as f:
        f.write(textwrap.dedent(text))


def _fake_pkg(root, value=1):
    """root/fakepkg: kernel/_a.py (f calls g) -> kernel/_b.py (g) -> util/_c.py (numba);
    util/_plain.py is imported but does not use numba; other/_x.py is not imported."""
    pkg = os.path.join(root, "fakepkg")
    _write(os.path.join(pkg, "__init__.py"), "")
    _write(os.path.join(pkg, "kernel", "__init__.py"), "")
    _write(os.path.join(pkg, "util", "__init__.py"), "")
    _write(os.path.join(pkg, "other", "__init__.py"), "")
    _write(os.path.join(pkg, "kernel", "_a.py"), """\
        from numba import njit
        from ._b import g
        from ..util import _plain  # noqa: F401


        @njit(cache=True)
        def f():
            return g() + 0
        """)
    _write(os.path.join(pkg, "kernel", "_b.py"), f"""\
        from numba import njit
        from fakepkg.util._c import h


        @njit(cache=True)
        def g():
            return {value} + h()
        """)
    _write(os.path.join(pkg, "util", "_c.py"), """\
        from numba import njit


        @njit(cache=True)
        def h():
            return 0
        """)
    _write(os.path.join(pkg, "util", "_plain.py"), "X = 1  # uses no numba\n")
    _write(os.path.join(pkg, "other", "_x.py"), "from numba import njit\n\n\n@njit\ndef q():\n    return 1\n")
    return pkg


def test_kernel_sources_follow_imports_and_keep_numba_modules(tmp_path):
    pkg = _fake_pkg(str(tmp_path))
    got = [os.path.relpath(p, pkg) for p in S.kernel_sources(pkg_root=pkg, pkg_name="fakepkg")]
    assert got == [os.path.join("kernel", "_a.py"), os.path.join("kernel", "_b.py"), os.path.join("util", "_c.py")]


def test_pwlsim_kernel_group_contains_the_kernel_modules():
    names = {os.path.basename(p) for p in S.kernel_sources()}
    assert {"_kernel.py", "_propagate.py", "_blocks.py"} <= names
    assert "_stamp.py" not in names


def test_memo_reuses_the_import_graph_until_a_source_changes(tmp_path, monkeypatch):
    pkg = _fake_pkg(str(tmp_path))
    want = S.kernel_sources(pkg_root=pkg, pkg_name="fakepkg")
    assert S.kernel_sources_memo(pkg_root=pkg, pkg_name="fakepkg") == want
    assert os.path.isfile(os.path.join(pkg, "kernel", "__pycache__", S.MEMO_NAME))
    walk = S.kernel_sources

    def no_walk(*a, **k):
        raise AssertionError("the import graph was walked again")

    monkeypatch.setattr(S, "kernel_sources", no_walk)
    assert S.kernel_sources_memo(pkg_root=pkg, pkg_name="fakepkg") == want  # unchanged tree: reused
    monkeypatch.setattr(S, "kernel_sources", walk)
    # a callee starts importing a new numba module: the memo must not hide it
    _write(os.path.join(pkg, "util", "_d.py"), "from numba import njit\n\n\n@njit(cache=True)\ndef k():\n    return 3\n")
    with open(os.path.join(pkg, "kernel", "_b.py"), "a") as f:
        f.write("from fakepkg.util._d import k  # noqa: E402,F401\n")
    got = [os.path.relpath(p, pkg) for p in S.kernel_sources_memo(pkg_root=pkg, pkg_name="fakepkg")]
    assert got == [os.path.join("kernel", "_a.py"), os.path.join("kernel", "_b.py"), os.path.join("util", "_c.py"),
                   os.path.join("util", "_d.py")]
    # a corrupt memo is ignored and rewritten
    with open(os.path.join(pkg, "kernel", "__pycache__", S.MEMO_NAME), "w") as f:
        f.write("{not json")
    assert [os.path.relpath(p, pkg) for p in S.kernel_sources_memo(pkg_root=pkg, pkg_name="fakepkg")] == got


def test_pwlsim_memo_equals_the_walk():
    assert S.kernel_sources_memo() == S.kernel_sources()


def test_refresh_deletes_only_the_group_cache_files_on_a_change(tmp_path, monkeypatch):
    monkeypatch.setattr(S, "cache_dirs", lambda p: [os.path.join(os.path.dirname(p), "__pycache__")])
    pkg = _fake_pkg(str(tmp_path))
    paths = S.kernel_sources(pkg_root=pkg, pkg_name="fakepkg")
    pc = os.path.join(pkg, "kernel", "__pycache__")
    os.makedirs(pc)
    files = ["_a.f-6.py311.nbi", "_a.f-6.py311.1.nbc", "_b.g-5.py311.nbi", "_b.g-5.py311.1.nbc"]
    keep = ["_a.cpython-311.pyc", "_ab.z-1.py311.nbi", "_other.f-1.py311.nbc"]

    def touch():
        for fn in files + keep:
            open(os.path.join(pc, fn), "w").close()

    touch()
    # no stamp yet: the cache may be stale
    deleted = S.refresh_numba_cache(paths, pkg_root=pkg)
    assert sorted(os.path.basename(p) for p in deleted) == sorted(files)
    assert sorted(os.listdir(pc)) == sorted(keep + [S.STAMP_NAME])
    stamp = open(os.path.join(pc, S.STAMP_NAME)).read().strip()
    assert stamp == S.sources_hash(paths, pkg_root=pkg)
    # unchanged sources: nothing deleted
    touch()
    assert S.refresh_numba_cache(paths, pkg_root=pkg) == []
    # a change in any module (here the one that is not the caller) drops all
    _fake_pkg(str(tmp_path), value=2)
    deleted = S.refresh_numba_cache(paths, pkg_root=pkg)
    assert sorted(os.path.basename(p) for p in deleted) == sorted(files)
    # the util module's in-tree directory got its own stamp
    assert os.path.isfile(os.path.join(pkg, "util", "__pycache__", S.STAMP_NAME))


_RUNNER = """\
import importlib.util, sys
sys.path.insert(0, {root!r})
spec = importlib.util.spec_from_file_location("stamp", {stamp!r})
S = importlib.util.module_from_spec(spec)
spec.loader.exec_module(S)
if {use!r}:
    S.refresh_numba_cache(S.kernel_sources_memo(pkg_root={pkg!r}, pkg_name="fakepkg"), pkg_root={pkg!r})
from fakepkg.kernel._a import f
print("VALUE", f())
"""


def _run(tmp_path, pkg, use, env):
    code = _RUNNER.format(root=str(tmp_path), stamp=S.__file__, pkg=pkg, use=use)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr
    return int(p.stdout.split("VALUE")[1])


@pytest.mark.parametrize("cache_dir", [False, True], ids=["in-tree", "NUMBA_CACHE_DIR"])
def test_edit_of_a_callee_module_is_seen_after_the_stamp_check(tmp_path, cache_dir):
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "NUMBA_DISABLE_JIT")}
    if cache_dir:
        env["NUMBA_CACHE_DIR"] = str(tmp_path / "nbcache")
    pkg = _fake_pkg(str(tmp_path), value=1)
    assert _run(tmp_path, pkg, True, env) == 1
    _fake_pkg(str(tmp_path), value=2)  # edit the callee only (same line numbers)
    # plain numba, without the stamp check, loads f compiled against the old g here and
    # returns 1 with numba 0.68 (the defect this guards against); not asserted, since a
    # numba that fixes it would return 2; the stamped runs after it must see the edit
    _run(tmp_path, pkg, False, env)
    assert _run(tmp_path, pkg, True, env) == 2
    assert _run(tmp_path, pkg, True, env) == 2  # and the fresh cache is kept
