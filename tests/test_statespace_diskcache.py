"""The on-disk configuration cache (pwlsim.statespace._diskcache).

A run that reads its configurations from the cache gives the same bits as one that
builds them; a file is used only for the model and code it was written by; a bad
file or directory never fails a run. A "new process" is simulated in-process by
``clear_build_cache()``, which forgets every configuration this process holds.
"""

import os
import pickle
import shutil
import warnings

import numpy as np
import pytest

from pwlsim import simulate
from pwlsim.circuit import Circuit, VoltageSource, ThreePhaseInverter
from pwlsim.control import SPWM3
from pwlsim.machines import PMSM, PMSMParams
from pwlsim.statespace import StateSpaceModel
from pwlsim.statespace import _diskcache as D
from pwlsim.statespace._compile import clear_build_cache

FIELDS = ("t", "signals", "integrals", "events", "event_config", "final_state")


def _drive(R_s=None, t_end=2e-3):
    """The R1 drive: two-level inverter, SPWM, PMSM at 4000 rpm (~90 configurations)."""
    par = PMSMParams() if R_s is None else PMSMParams(R_s=R_s)
    M = PMSM("M", ("a", "b", "c"), par, 4000.0)
    c = Circuit("r1").add(VoltageSource("Vdc", "p", "0", value=800.0)).add(
        ThreePhaseInverter("inv", "p", "0", "a", "b", "c")).add(M)
    kw = dict(t_end=t_end, dt=1.3e-6, controls=[SPWM3("inv", 20e3, 0.87, M.omega_e / (2 * np.pi), theta0=1.79)],
              probes=["I(M.La)", "I(M.Lb)"], x0=M.steady_phase_currents(0.0, 125.0))
    return c, kw


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("PWLSIM_CACHE_DIR", str(tmp_path / "pwc"))
    clear_build_cache()
    yield tmp_path / "pwc" / "configurations"
    clear_build_cache()


def _files(d):
    return sorted(p for p in d.glob("*.pkl")) if d.exists() else []


def test_a_new_process_reads_what_an_earlier_one_built_and_gives_the_same_bits(cache, monkeypatch):
    c, kw = _drive()
    built = simulate(c, **kw)
    n = built.stats["configurations_built"]
    assert n > 10 and built.stats["configurations_loaded"] == 0
    assert len(_files(cache)) == 1 and not list(cache.glob(".tmp-*"))

    clear_build_cache()

    def no_build(self, mask):
        raise AssertionError(f"configuration {mask} built although it is on disk")

    monkeypatch.setattr(StateSpaceModel, "_build", no_build)
    loaded = simulate(c, **kw)
    assert loaded.stats["configurations_built"] == 0 and loaded.stats["configurations_loaded"] == n
    for f in FIELDS:
        assert np.array_equal(getattr(built, f), getattr(loaded, f)), f


def test_the_file_keeps_the_configurations_of_every_run(cache):
    """A run that visits other configurations adds them; those it did not visit stay."""
    c, kw = _drive(t_end=0.5e-3)
    a = simulate(c, **kw).stats["configurations_built"]
    clear_build_cache()
    kw_long = dict(kw, t_end=3e-3)
    r = simulate(c, **kw_long)
    assert r.stats["configurations_loaded"] == a and r.stats["configurations_built"] > 0
    clear_build_cache()
    again = simulate(c, **kw_long)
    assert again.stats["configurations_built"] == 0
    assert again.stats["configurations_loaded"] == a + r.stats["configurations_built"]


def test_another_model_or_other_code_is_a_new_file(cache, monkeypatch):
    c, kw = _drive()
    n = simulate(c, **kw).stats["configurations_built"]
    clear_build_cache()
    c2, kw2 = _drive(R_s=0.05)  # one resistance changed: other matrices
    assert simulate(c2, **kw2).stats["configurations_built"] == n
    assert len(_files(cache)) == 2
    clear_build_cache()
    monkeypatch.setattr(D, "_code_key", "0" * 64)  # as after an edit of the builder's sources
    assert simulate(c, **kw).stats["configurations_built"] == n
    assert len(_files(cache)) == 3


def test_code_key_follows_the_sources(tmp_path):
    pkg = tmp_path / "pkg"
    for s in D.SOURCES:
        src = os.path.join(D._PKG_ROOT, s)
        if os.path.isdir(src):
            shutil.copytree(src, pkg / s, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy(src, pkg / s)
    k0 = D.code_key(pkg_root=str(pkg))
    assert k0 == D.code_key()  # the same sources
    f = pkg / "statespace" / "_compile.py"
    f.write_text(f.read_text() + "\n# an edit\n")
    k1 = D.code_key(pkg_root=str(pkg))
    assert k1 != k0
    (pkg / "circuit" / "_new.py").write_text("x = 1\n")  # a new module of the builder
    assert D.code_key(pkg_root=str(pkg)) not in (k0, k1)
    assert D.code_key(pkg_root=str(tmp_path / "no-sources")) is None  # e.g. a bytecode-only install


def test_the_key_covers_the_numerics(monkeypatch):
    """Another BLAS, CPU or pwlsim version is another key (another host may round an
    eigen-decomposition differently)."""
    import pwlsim

    k0 = D.code_key()
    for target, name, value in ((D, "_numerics", lambda: "numpy 0; blas other; x86_64 another CPU"),
                                (pwlsim, "__version__", "9.9.9")):
        with monkeypatch.context() as m:
            m.setattr(D, "_code_key", None)
            m.setattr(target, name, value)
            assert D.code_key() != k0
    assert D.code_key() == k0


@pytest.mark.parametrize("content", [b"", b"not a pickle", None, "changed"])
def test_a_bad_file_is_a_miss_and_is_replaced(cache, content):
    c, kw = _drive()
    ref = simulate(c, **kw)
    n = ref.stats["configurations_built"]
    (path,) = _files(cache)
    if content is None:  # a well-formed file of other code
        with open(path, "rb") as fh:
            blob = pickle.load(fh)
        blob["code"] = "another"
        content = pickle.dumps(blob)
    elif content == "changed":  # a well-formed file whose data changed (an eigenvalue x 1.001):
        with open(path, "rb") as fh:  # it moved the buck's output by 0.07 V unseen
            blob = pickle.load(fh)
        configs = pickle.loads(blob["configs"])
        cfg = next(iter(configs.values()))
        cfg.lam[...] = cfg.lam * 1.001
        blob["configs"] = pickle.dumps(configs)
        content = pickle.dumps(blob)
    path.write_bytes(content)
    clear_build_cache()
    r = simulate(c, **kw)
    assert r.stats["configurations_built"] == n and r.stats["configurations_loaded"] == 0
    for f in FIELDS:
        assert np.array_equal(getattr(ref, f), getattr(r, f)), f
    clear_build_cache()
    assert simulate(c, **kw).stats["configurations_loaded"] == n  # replaced by a good one


@pytest.mark.parametrize("value", ["off", "OFF", "0", "none", ""])
def test_disabled(tmp_path, monkeypatch, value):
    monkeypatch.setenv("PWLSIM_CACHE_DIR", value)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setenv("HOME", str(tmp_path))
    assert D.cache_dir() is None and D.model_path("x") is None
    clear_build_cache()
    c, kw = _drive(t_end=0.3e-3)
    try:
        assert simulate(c, **kw).stats["configurations_built"] > 0
    finally:
        clear_build_cache()
    assert not list(tmp_path.rglob("*.pkl"))


def test_default_location(tmp_path, monkeypatch):
    monkeypatch.delenv("PWLSIM_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert D.cache_dir() == str(tmp_path / "xdg" / "pwlsim" / "configurations")
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert D.cache_dir() == str(tmp_path / "home" / ".cache" / "pwlsim" / "configurations")


def test_an_unwritable_directory_warns_and_the_run_goes_on(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv("PWLSIM_CACHE_DIR", str(blocker))  # .../a-file/configurations cannot be made
    D._warned.clear()
    clear_build_cache()
    c, kw = _drive(t_end=0.3e-3)
    try:
        with pytest.warns(RuntimeWarning, match="configuration cache not written"):
            r = simulate(c, **kw)
        assert r.stats["configurations_built"] > 0 and np.all(np.isfinite(r.signals))
        clear_build_cache()
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # once per directory
            simulate(c, **kw)
    finally:
        clear_build_cache()


def test_cli_cache_shows_and_clears(cache, capsys):
    import json

    from pwlsim.cli import main

    c, kw = _drive(t_end=0.3e-3)
    simulate(c, **kw)
    assert main(["cache", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["directory"] == str(cache) and info["models"] == 1 and info["bytes"] > 0
    assert main(["cache", "--clear", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["removed"] == 1 and not _files(cache)


def test_processes_merge_what_they_write(cache):
    """A process that saves after another one wrote the file keeps the other's too."""
    import subprocess
    import sys

    assert D.save("model-x", {1: "one"})
    code = "from pwlsim.statespace import _diskcache as D; assert D.save('model-x', {2: 'two'})"
    subprocess.run([sys.executable, "-c", code], check=True, env=dict(os.environ))
    assert D.save("model-x", {1: "one", 3: "three"})
    assert D.load("model-x") == {1: "one", 2: "two", 3: "three"}


def test_a_file_others_can_write_is_not_unpickled(cache):
    assert D.save("model-y", {1: "one"})
    path = D.model_path("model-y")
    os.chmod(path, 0o666)
    assert D.load("model-y") == {}
    os.chmod(path, 0o600)
    assert D.load("model-y") == {1: "one"}


def test_a_failed_write_is_not_retried(cache, monkeypatch):
    calls = []
    real = D.pickle.dumps
    monkeypatch.setattr(D.pickle, "dumps", lambda *a, **k: calls.append(1) or real(*a, **k))
    monkeypatch.setattr(D, "MAX_BYTES", 10)
    monkeypatch.setattr(D, "_failed", set())
    assert not D.save("model-z", {1: "x" * 100}) and len(calls) == 2  # the configurations, the file
    assert not D.save("model-z", {1: "x" * 100}) and len(calls) == 2  # not pickled again
    assert not _files(cache)


def test_the_directory_is_pruned_least_recently_used_first(cache, monkeypatch):
    monkeypatch.setenv("PWLSIM_CACHE_MAX_MB", str(2.5 / 1024))  # 2.5 KiB: room for two files
    for name in ("m1", "m2"):
        assert D.save(name, {1: "x" * 1000})
    os.utime(D.model_path("m1"), ns=(1, 1))  # m1 is the oldest ...
    assert D.load("m1")  # ... until it is read again: m2 is now the least recently used
    assert D.save("m3", {1: "x" * 1000})
    assert sorted(p.name for p in _files(cache)) == sorted(
        os.path.basename(D.model_path(m)) for m in ("m1", "m3"))


def test_a_run_that_builds_nothing_writes_nothing(cache):
    c, kw = _drive(t_end=0.3e-3)
    simulate(c, **kw)
    (path,) = _files(cache)
    before = path.stat().st_mtime_ns
    r = simulate(c, **kw)
    assert r.stats["configurations_built"] == r.stats["configurations_added"] == 0
    assert path.stat().st_mtime_ns == before


def test_a_failed_run_keeps_what_it_built(cache):
    from pwlsim import SimulationError
    from pwlsim.circuit import Inductor, Resistor, Switch
    from pwlsim.control import GateSchedule

    c = Circuit("cut").add(VoltageSource("V1", "a", "0", value=10.0)).add(Switch("S1", "a", "b", gate="g"))
    c.add(Inductor("Lchoke", "b", "c", L=1e-3)).add(Resistor("R1", "c", "0", R=1.0))
    ctl = [GateSchedule(((0.0, "g", 1), (503e-6, "g", 0)))]
    with pytest.raises(SimulationError):
        simulate(c, t_end=1e-3, dt=1e-5, controls=ctl)
    assert len(_files(cache)) == 1


def test_cli_cache_shows_and_clears_the_specialised_kernels(cache, capsys, monkeypatch):
    import json

    from pwlsim.cli import main
    from pwlsim.kernel import _specialise as SP

    monkeypatch.setattr(SP, "_LOADED", {})
    kd = cache.parent / "kernels"
    (kd / "__pycache__").mkdir(parents=True)
    (kd / "k_0123.py").write_text("x = 1\n")
    (kd / "__pycache__" / "k_0123.run_kernel-1.py311.nbi").write_bytes(b"\0" * 10)
    assert main(["cache", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)["kernels"]
    assert info["directory"] == str(kd) and info["files"] == 2 and info["bytes"] == 16
    assert main(["cache", "--clear", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["kernels"]["removed"] == 2
    assert not list(kd.rglob("k_*"))


def test_a_bad_size_limit_warns_once_and_uses_the_default(monkeypatch):
    monkeypatch.setenv("PWLSIM_CACHE_MAX_MB", "abc")
    monkeypatch.setattr(D, "_WARNED_MAX", set())
    with pytest.warns(RuntimeWarning, match="PWLSIM_CACHE_MAX_MB='abc'"):
        assert D._max_bytes_dir() == 1024 * 2**20
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert D._max_bytes_dir() == 1024 * 2**20
    monkeypatch.setenv("PWLSIM_CACHE_MAX_MB", "2")
    assert D._max_bytes_dir() == 2 * 2**20
