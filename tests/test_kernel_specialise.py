"""The kernel specialised to one circuit structure (pwlsim.kernel._specialise).

It must give *bit-identical* results to the general kernel (it is the same syntax
tree with the structure as constants; no floating-point operation is reordered).
One run compiles it (~25-40 s, once per suite: the conftest turns the on-disk caches
off); the other tests check the generator without compiling.
"""

import ast
import os
import warnings

import numpy as np
import pytest

from pwlsim import ParameterError, simulate
from pwlsim._simulate import SimSettings
from pwlsim.circuit import Capacitor, Circuit, Resistor, ThreePhaseInverter, VoltageSource
from pwlsim.control import PWM, SPWM3
from pwlsim.kernel import _specialise as SP
from pwlsim.machines import PMSM, PMSMParams


def _drive():
    """Three-phase inverter with a DC link (source resistance, capacitor) on a PMSM,
    natural-sampled SPWM with dead time: transistor/diode commutations, diode
    freewheeling in the dead time, current zero crossings, conduction integrals."""
    c = Circuit("spec")
    c.add(VoltageSource("Vdc", "s", "0", value=800.0))
    c.add(Resistor("Rs", "s", "p", R=0.02))
    c.add(Capacitor("Cdc", "p", "0", C=200e-6))
    c.add(ThreePhaseInverter("inv", "p", "0", "a", "b", "c", V_ce0=0.8, R_on=2e-3, V_f=0.9, R_D=1.5e-3))
    mot = PMSMParams()
    M = PMSM("M", ("a", "b", "c"), mot, 3000.0)
    c.add(M)
    we = mot.p * 3000.0 * 2 * np.pi / 60
    ctl = [SPWM3("inv", 20e3, 0.8, we / (2 * np.pi), theta0=1.7, dead_time=1e-6)]
    net = c.compile()
    x0 = np.zeros(len(net.state_names()))
    x0[net.state_names().index("V(Cdc)")] = 800.0
    return c, ctl, x0


def _run(specialise):
    c, ctl, x0 = _drive()
    return simulate(c, t_end=4e-3, dt=10e-6, controls=ctl, x0=x0,
                    probes=["I(M.La)", "I(M.Lb)", "V(p)", "V(a,b)", "I(inv.a.hi.T)", "I(inv.a.lo.D)"],
                    settings={"specialise": specialise})


def test_bit_identical_to_the_general_kernel():
    g0 = _run(False)  # (also fills the in-process configuration cache: the counts of
    s = _run(True)    # iterations resumed after a configuration build differ in a first run)
    g = _run(False)
    assert any(f.signatures for f in SP._LOADED.values())  # the specialised kernel ran
    assert np.array_equal(g0.signals, g.signals) and np.array_equal(g0.events, g.events)
    assert g.stats["located_crossings"] > 0 and g.stats["events"] > 500  # the branches ran
    assert np.array_equal(g.t, s.t)
    assert np.array_equal(g.signals, s.signals)
    assert g.integral_names == s.integral_names and len(g.integral_names) > 10
    assert np.array_equal(g.integrals, s.integrals)
    assert np.array_equal(g.events, s.events)
    assert np.array_equal(g.event_config, s.event_config)
    assert np.array_equal(g.final_state, s.final_state)
    for k, v in g.stats.items():
        if k not in ("wall_time_s", "configurations_added", "configurations_built", "configurations_loaded"):
            assert s.stats[k] == v, k
    assert g.energy == s.energy


def test_bit_identical_on_the_general_path_with_substep_records_and_no_integrals():
    # another structure: fast_path off, record_substeps on, integrals off (empty tables)
    def run(spec):
        c, ctl, x0 = _drive()
        return simulate(c, t_end=2e-3, dt=10e-6, controls=ctl, x0=x0, probes=["I(M.La)", "V(p)"],
                        settings={"specialise": spec, "fast_path": False, "record_substeps": True,
                                  "integrals": False})

    run(False)
    s, g = run(True), run(False)
    assert len(g.t) > 400 and len(g.integral_names) == 0
    for a, b in ((g.t, s.t), (g.signals, s.signals), (g.events, s.events), (g.final_state, s.final_state)):
        assert np.array_equal(a, b)


def test_bit_identical_on_a_drive_cycle_with_speed_driven_sources():
    # the closed-loop conventional drivetrain: speed-driven back-EMF sources (the kernel
    # rewrites their frequencies), FOC, boost and profile blocks, the event sink
    from pwlsim.scenario import load_scenario
    from pwlsim.studies._cycle_switching import run_cycle_switching

    sc = load_scenario()
    run_cycle_switching(sc, "highway", dt=25e-6, t_end=0.3)  # (fills the configuration cache, as above)
    s = run_cycle_switching(sc, "highway", dt=25e-6, t_end=0.3, specialise=True)
    g = run_cycle_switching(sc, "highway", dt=25e-6, t_end=0.3)
    for k in ("eta_eq19", "energy_J", "tracking", "events", "energy_audit_relative_residual"):
        assert g[k] == s[k], k
    assert {a: b for a, b in g["stats"].items() if a != "wall_time_s"} == \
        {a: b for a, b in s["stats"].items() if a != "wall_time_s"}
    assert g["stats"]["events"] > 1000
    for a, b in zip(g["_series"].values(), s["_series"].values()):
        assert np.array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.parametrize("other, match", [
    ({"pwm": True}, "blk_kind differs"),  # one block as before, of another kind
    # (one probe fewer: the device rows start one row earlier)
    ({"probes": ["I(M.La)", "I(M.Lb)", "V(p)", "V(a,b)", "I(inv.a.hi.T)"]}, "rec_rows has another length|row_dev_i"),
    ({"settings": {"specialise": True, "fast_path": False}}, "argument fast differs"),
    ({"x0_extra": True}, "specialised run_kernel: "),  # (a resistor more: an integral channel more too)
])
def test_the_specialised_kernel_refuses_another_structure(monkeypatch, other, match):
    # its loops run to literal sizes over frozen tables without bounds checks: the
    # arrays of another structure must stop it, not be read out of range
    real, got = SP.specialised_kernel, []
    monkeypatch.setattr(SP, "specialised_kernel", lambda struct: got.append(real(struct)) or got[-1])
    _run(True)
    monkeypatch.setattr(SP, "specialised_kernel", lambda struct: got[0])  # the kernel of _run's structure
    c, ctl, x0 = _drive()
    if other.get("x0_extra"):
        c.add(Resistor("Rx", "p", "q", R=1.0))  # an RC branch: one state more
        c.add(Capacitor("Cx", "q", "0", C=1e-6))
        net = c.compile()
        x0 = np.zeros(len(net.state_names()))
    kw = dict(t_end=1e-4, dt=10e-6, x0=x0, settings={"specialise": True},
              probes=["I(M.La)", "I(M.Lb)", "V(p)", "V(a,b)", "I(inv.a.hi.T)", "I(inv.a.lo.D)"])
    if other.get("pwm"):
        ctl = [PWM("inv.a.hi", 20e3, 0.5, gate_comp="inv.a.lo")]
    kw.update({k: v for k, v in other.items() if k not in ("x0_extra", "pwm")}, controls=ctl)
    with pytest.raises(ValueError, match=match):
        simulate(c, **kw)


def _struct(**over):
    s = dict(dev_kind=np.array([1, 2, 1, 2]), dev_gate=np.array([0, -1, 1, -1]), in_group=np.array([0, 0, 1]),
             in_kind=np.array([0, 1, 2]), in_signal=np.zeros(3, np.int64), rec_rows=np.arange(2),
             int_kind=np.array([0, 1]), int_row=np.array([3, 3]), int_in=np.array([0, 0]), blk_kind=np.array([3]),
             row_dev_i=2, row_dev_v=6, fast=1, rec_sub=0, n=2, n_out=10, ngrp=2)
    s.update(over)
    return s


def test_generated_source_has_the_structure_as_constants():
    text = SP.generated_source(SP._structure(_struct()), cache=True)
    compile(text, "generated", "exec")  # valid Python
    tree = ast.parse(text)
    fn = [n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "run_kernel"][0]
    assigns = {n.targets[0].id: n.value.value for n in fn.body
               if isinstance(n, ast.Assign) and isinstance(n.targets[0], ast.Name) and isinstance(n.value, ast.Constant)}
    assert {k: assigns[k] for k in SP.SIZES} == dict(n=2, m=3, nd=4, n_out=10, nb=1, ngrp=2, ni=2, nrec=2)
    assert "_S_dev_kind = np.array([1, 2, 1, 2], dtype=np.int64)" in text
    # no read of a structure parameter is left: they are renamed or replaced
    names = {n.id for n in ast.walk(fn) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Load)}
    assert not names & set(SP.STRUCT_SCALARS)
    assert "_S_dev_kind" in names and "dev_kind" in names  # subscripts constant; helper arguments passed on
    n_guard = len(SP._guard(SP._structure(_struct())))  # (the guard reads the arguments it checks)
    for node in ast.walk(ast.Module(body=fn.body[n_guard:], type_ignores=[])):
        if isinstance(node, ast.Subscript) and isinstance(node.value, ast.Name):
            assert node.value.id not in SP.STRUCT_ARRAYS
    assert "cache=True" in text and "cache=False" in SP.generated_source(SP._structure(_struct()), cache=False)


def test_structures_get_their_own_kernels():
    h = "0" * 64
    a = SP._key(SP._structure(_struct()), h)
    assert a == SP._key(SP._structure(_struct(dev_kind=[1, 2, 1, 2])), h)  # canonical: list or array
    assert a != SP._key(SP._structure(_struct(dev_gate=np.array([1, -1, 0, -1]))), h)
    assert a != SP._key(SP._structure(_struct(fast=0)), h)
    assert a != SP._key(SP._structure(_struct(n=3)), h)
    assert a != SP._key(SP._structure(_struct()), "1" * 64)  # another kernel source


def test_generator_and_kernel_must_agree(monkeypatch):
    monkeypatch.setitem(SP.SIZES, "n_bogus", "n")
    with pytest.raises(RuntimeError, match="n_bogus"):
        SP.generated_source(SP._structure(_struct()), cache=True)


def test_structure_entries_are_checked():
    with pytest.raises(ValueError, match="dev_kind"):
        SP._structure(_struct(dev_kind=np.array([[1, 2]])))
    with pytest.raises(ValueError, match="in_group"):
        SP._structure(_struct(in_group=np.array([0.5, 1.0])))


def test_written_to_the_cache_directory_once(tmp_path, monkeypatch):
    monkeypatch.setenv("PWLSIM_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(SP, "_LOADED", {})
    assert SP.kernel_dir() == str(tmp_path / "kernels")
    f1 = SP.specialised_kernel(_struct())  # generated and imported, not compiled (not called)
    files = list((tmp_path / "kernels").glob("k_*.py"))
    assert len(files) == 1 and "cache=True" in files[0].read_text()
    assert SP.specialised_kernel(_struct()) is f1
    monkeypatch.setattr(SP, "_LOADED", {})
    mtime = files[0].stat().st_mtime_ns
    SP.specialised_kernel(_struct())  # another process: the same file, not rewritten
    assert files[0].stat().st_mtime_ns == mtime
    assert not list((tmp_path / "kernels").glob(".k_*"))  # no temporary left


def test_cache_off_uses_a_directory_of_the_process(monkeypatch):
    monkeypatch.setenv("PWLSIM_CACHE_DIR", "off")
    monkeypatch.setattr(SP, "_LOADED", {})
    assert SP.kernel_dir() is None
    fn = SP.specialised_kernel(_struct(n=5))
    path = fn.py_func.__code__.co_filename
    assert path.startswith(SP._tmp_dir()) and "cache=False" in open(path).read()


def test_the_setting_is_checked():
    with pytest.raises(ParameterError, match="specialise"):
        SimSettings(dt=1e-6, t_end=1e-3, specialise="yes")
    with pytest.raises(ParameterError, match="specialise"):
        simulate(_drive()[0], t_end=1e-3, dt=1e-5, settings={"specialise": 1})


@pytest.mark.parametrize("where", ["kernels", "kernels/__pycache__"])
def test_a_directory_others_may_write_is_not_used(tmp_path, monkeypatch, where):
    # a generated module, and numba's pickled cache index beside it, run as code: from a
    # directory another user could write they would be code anyone could plant
    monkeypatch.setenv("PWLSIM_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(SP, "_LOADED", {})
    (tmp_path / where).mkdir(parents=True)
    (tmp_path / where).chmod(0o777)
    monkeypatch.setattr(SP, "_WARNED", set())
    with pytest.warns(RuntimeWarning, match="not this user's alone"):
        fn = SP.specialised_kernel(_struct(n=4))
    path = fn.py_func.__code__.co_filename
    assert path.startswith(SP._tmp_dir()) and "cache=False" in open(path).read()
    assert not list((tmp_path / "kernels").glob("k_*.py"))


def _kernel_file(**kw):
    """Where specialised_kernel put a fresh structure's module, and what it warned."""
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        fn = SP.specialised_kernel(_struct(**kw))
    return fn.py_func.__code__.co_filename, [str(x.message) for x in w]


def _fresh(monkeypatch, cache):
    monkeypatch.setenv("PWLSIM_CACHE_DIR", str(cache))
    monkeypatch.setattr(SP, "_LOADED", {})
    monkeypatch.setattr(SP, "_WARNED", set())


@pytest.mark.parametrize("mode, used", [(0o777, False), (0o775, False), (0o1777, True), (0o755, True)])
def test_a_directory_above_that_others_may_write_is_not_used(tmp_path, monkeypatch, mode, used):
    # whoever may write a directory above the cache can rename the cache away and put
    # theirs in its place after the check; a sticky directory (/tmp) forbids that
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(mode)
    _fresh(monkeypatch, shared / "me" / "pwlsim")
    path, warned = _kernel_file(n=8)
    if used:
        assert path.startswith(str(shared)) and not warned
    else:
        assert path.startswith(SP._tmp_dir()) and "cache=False" in open(path).read()
        assert len(warned) == 1 and "a directory above it" in warned[0]


def test_symbolic_links_are_judged_by_where_they_lead(tmp_path, monkeypatch):
    private = tmp_path / "private"
    private.mkdir(mode=0o700)
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    # a link in a directory anyone may write, into a private one: the kernel goes to the
    # real location, so a repointed link cannot redirect it later
    (shared / "link").symlink_to(private)
    _fresh(monkeypatch, shared / "link")
    path, warned = _kernel_file(n=9)
    assert path.startswith(str(private / "kernels")) and not warned
    # a link in a private directory, into one anyone may write: not used
    (private / "out").symlink_to(shared)
    _fresh(monkeypatch, private / "out" / "cache")
    path, warned = _kernel_file(n=10)
    assert path.startswith(SP._tmp_dir()) and "a directory above it" in warned[0]


@pytest.mark.skipif(not hasattr(os, "getuid") or os.getuid() != 0, reason="needs root to give a directory away")
def test_a_directory_above_owned_by_another_user_is_not_used(tmp_path, monkeypatch):
    theirs = tmp_path / "theirs"
    theirs.mkdir(mode=0o755)
    os.chown(theirs, 12345, 12345)
    _fresh(monkeypatch, theirs / "cache")
    os.makedirs(theirs / "cache", mode=0o700)  # (ours, but inside theirs)
    path, warned = _kernel_file(n=11)
    assert path.startswith(SP._tmp_dir()) and "a directory above it" in warned[0]


@pytest.mark.parametrize("mode, used", [(0o777, False), (0o700, True)])
def test_numba_cache_dir_must_be_this_users_alone(tmp_path, monkeypatch, mode, used):
    # with NUMBA_CACHE_DIR set, numba keeps the kernel's pickled index there
    from numba.core import config

    nc = tmp_path / "numba"
    nc.mkdir()
    nc.chmod(mode)
    monkeypatch.setattr(config, "CACHE_DIR", str(nc))
    _fresh(monkeypatch, tmp_path / "pwlsim")
    path, warned = _kernel_file(n=12)
    if used:
        assert path.startswith(str(tmp_path / "pwlsim")) and not warned
    else:
        assert path.startswith(SP._tmp_dir()) and "NUMBA_CACHE_DIR" in warned[0]


def test_numba_cache_dir_subdirectory_is_made_private_and_checked(tmp_path, monkeypatch):
    # numba keeps a kernel's index in NUMBA_CACHE_DIR/<dir>_<sha1 of dir>, which it would
    # make with the process's umask (group-writable under umask 002)
    from numba.core import caching, config

    nc = tmp_path / "numba"
    nc.mkdir(mode=0o700)
    monkeypatch.setattr(config, "CACHE_DIR", str(nc))
    (tmp_path / "pwlsim").mkdir(mode=0o700)
    _fresh(monkeypatch, tmp_path / "pwlsim")
    old = os.umask(0o002)
    try:
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            fn = SP.specialised_kernel(_struct(n=13))
    finally:
        os.umask(old)
    path = fn.py_func.__code__.co_filename
    assert path.startswith(str(tmp_path / "pwlsim")) and not w
    sub = nc / caching._CacheLocator.get_suitable_cache_subpath(path)
    assert fn._cache._cache_path == str(sub)  # where numba itself will keep the index
    assert sub.is_dir() and sub.stat().st_mode & 0o777 == 0o700
    # one that others may write already (made before): not used
    sub.chmod(0o770)
    _fresh(monkeypatch, tmp_path / "pwlsim")
    path, warned = _kernel_file(n=14)
    assert path.startswith(SP._tmp_dir()) and "NUMBA_CACHE_DIR" in warned[0]


def test_numba_cache_dir_given_through_a_link_others_could_repoint_is_not_used(tmp_path, monkeypatch):
    # numba opens NUMBA_CACHE_DIR as given: a link in a directory anyone may write could
    # be repointed after the check, though where it leads now is private
    from numba.core import config

    private = tmp_path / "private"
    private.mkdir(mode=0o700)
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    (shared / "nc").symlink_to(private)
    monkeypatch.setattr(config, "CACHE_DIR", str(shared / "nc"))
    (tmp_path / "pwlsim").mkdir(mode=0o700)
    _fresh(monkeypatch, tmp_path / "pwlsim")
    path, warned = _kernel_file(n=15)
    assert path.startswith(SP._tmp_dir()) and "NUMBA_CACHE_DIR" in warned[0]
    # the same link in a private directory: used
    (private / "nc2").mkdir(mode=0o700)
    (tmp_path / "pwlsim" / "link").symlink_to(private / "nc2")
    monkeypatch.setattr(config, "CACHE_DIR", str(tmp_path / "pwlsim" / "link"))
    _fresh(monkeypatch, tmp_path / "pwlsim")
    path, warned = _kernel_file(n=16)
    assert path.startswith(str(tmp_path / "pwlsim")) and not warned


def test_the_module_runs_the_generated_text_not_the_file(tmp_path, monkeypatch):
    monkeypatch.setenv("PWLSIM_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(SP, "_LOADED", {})
    fn = SP.specialised_kernel(_struct(n=6))
    path = fn.py_func.__code__.co_filename
    with open(path, "a") as f:
        f.write("\nraise RuntimeError('planted')\n")
    monkeypatch.setattr(SP, "_LOADED", {})
    fn2 = SP.specialised_kernel(_struct(n=6))  # the file differs from the text: rewritten, not run
    assert "planted" not in open(fn2.py_func.__code__.co_filename).read()


def test_a_cache_directory_that_cannot_be_written_falls_back(tmp_path, monkeypatch):
    monkeypatch.setenv("PWLSIM_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(SP, "_LOADED", {})
    monkeypatch.setattr(SP, "_WARNED", set())
    real = SP._write_once

    def full(d, name, text):
        if d.startswith(str(tmp_path)):
            raise OSError(28, "No space left on device")
        return real(d, name, text)

    monkeypatch.setattr(SP, "_write_once", full)
    with pytest.warns(RuntimeWarning, match="No space left"):
        fn = SP.specialised_kernel(_struct(n=7))
    assert fn.py_func.__code__.co_filename.startswith(SP._tmp_dir())


def test_the_key_covers_the_generator_and_every_kernel_source(monkeypatch):
    import pwlsim.kernel._stamp as ST

    seen = []
    real = ST.sources_hash
    monkeypatch.setattr(ST, "sources_hash", lambda paths: seen.append(list(paths)) or real(paths))
    monkeypatch.setattr(SP, "_SRC_HASH", [])
    monkeypatch.setattr(SP, "_LOADED", {})
    monkeypatch.setenv("PWLSIM_CACHE_DIR", "off")
    SP.specialised_kernel(_struct(n=8))
    names = {p.replace("\\", "/").rsplit("/", 1)[-1] for p in seen[0]}
    assert {"_kernel.py", "_blocks.py", "_propagate.py", "_specialise.py"} <= names
