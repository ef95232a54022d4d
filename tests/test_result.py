"""Result object and its HDF5 file: round trips, streaming, atomic writes."""

import glob
import json
import os
import signal
import stat
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from helpers import buck
from pwlsim import ResultFileError, SimulationError, load_result, simulate
from pwlsim.circuit import Circuit, Inductor, Resistor, Switch, VoltageSource
from pwlsim.control import PWM, GateSchedule
from pwlsim.result import EVENT_COLUMNS

ARRAYS = ("t", "signals", "integrals", "events", "event_config", "final_state")
LISTS_DICTS = ("signal_names", "integral_names", "device_names", "state_names", "stats", "energy", "meta")


def _run(**kw):
    return simulate(buck(R_L=0.02, R_esr=0.01), t_end=2e-3, dt=1e-6, controls=[PWM("g", 20e3, 0.3)],
                    probes=["V(out)", "I(L1)", "V(sw)"], **kw)


def _assert_same(a, b):
    for f in ARRAYS:
        x, y = getattr(a, f), getattr(b, f)
        assert x.dtype == y.dtype and x.shape == y.shape, f
        assert np.array_equal(x, y), f
    for f in LISTS_DICTS:
        assert getattr(a, f) == getattr(b, f), f


def test_save_and_load_every_field(tmp_path):
    r = _run()
    assert len(r.events) > 100 and r.events.shape[1] == len(EVENT_COLUMNS)
    p = tmp_path / "r.h5"
    assert r.save(p) == str(p)
    back = load_result(p)
    _assert_same(r, back)
    assert back.path == str(p)
    # the views work on the loaded result
    np.testing.assert_array_equal(back["I(L1)"], r.signals[:, 1])
    np.testing.assert_array_equal(back.integral("int_i2(RL)"), r.integral("int_i2(RL)"))
    np.testing.assert_array_equal(back.events_of("D1"), r.events[r.events[:, 1] == r.device_names.index("D1")])
    json.dumps(back.summary())
    # no temporary file left behind
    assert sorted(os.listdir(tmp_path)) == ["r.h5"]
    # the layout is documented: units and names travel with the datasets
    with h5py.File(p, "r") as f:
        assert json.loads(f["signals"].attrs["units"]) == ["V", "A", "V"]
        assert json.loads(f["events"].attrs["columns"]) == list(EVENT_COLUMNS)
        assert f.attrs["circuit"] == "buck"


def test_streamed_run_equals_in_memory_run(tmp_path):
    p = tmp_path / "stream.h5"
    _run()  # the configurations built first (their returns count iterations): both runs below find them
    # small buffers: many flushes, so the file is written chunk by chunk
    streamed = _run(out=p, settings={"buffer": 64})
    mem = _run()
    streamed_file = load_result(p)
    assert streamed.path == str(p)
    for f in ARRAYS:
        assert np.array_equal(getattr(streamed_file, f), getattr(mem, f)), f
    for f in LISTS_DICTS:
        if f == "stats":
            continue  # wall time differs
        assert getattr(streamed_file, f) == getattr(mem, f), f
    s1 = {k: v for k, v in streamed_file.stats.items() if k != "wall_time_s"}
    s2 = {k: v for k, v in mem.stats.items() if k != "wall_time_s"}
    assert s1 == s2
    # keep=False: nothing in memory, everything in the file
    lean = _run(out=tmp_path / "lean.h5", keep=False)
    assert len(lean.t) == 0 and len(lean.events) == 0
    np.testing.assert_array_equal(load_result(tmp_path / "lean.h5").signals, mem.signals)


def test_failed_run_leaves_no_file(tmp_path):
    c = Circuit("cut").add(VoltageSource("V1", "a", "0", value=10.0)).add(Switch("S1", "a", "b", gate="g"))
    c.add(Inductor("L1", "b", "c", L=1e-3)).add(Resistor("R1", "c", "0", R=1.0))
    p = tmp_path / "fail.h5"
    with pytest.raises(SimulationError):
        simulate(c, t_end=1e-3, dt=1e-5, controls=[GateSchedule(((0.0, "g", 1), (5e-4, "g", 0)))], out=p)
    assert os.listdir(tmp_path) == []


def test_file_errors(tmp_path):
    with pytest.raises(ResultFileError, match="no such result file"):
        load_result(tmp_path / "none.h5")
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = 1
    with pytest.raises(ResultFileError) as exc:
        load_result(other)
    assert str(exc.value) == f"{str(other)!r} is not a pwlsim result file"  # (once: was wrapped in "cannot read")
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not hdf5 at all")
    with pytest.raises(ResultFileError, match="cannot read"):
        load_result(junk)
    with pytest.raises(ResultFileError, match="does not exist"):
        _run(out=tmp_path / "no_such_dir" / "r.h5")


def test_result_views_name_the_missing_key():
    r = _run()
    with pytest.raises(KeyError, match="no probe 'V(in)'".replace("(", r"\(").replace(")", r"\)")):
        r["V(in)"]
    with pytest.raises(KeyError, match="no integral"):
        r.integral("int_i(nothing)")


_KILL_SCRIPT = r"""
import sys
from pwlsim import simulate
from pwlsim.circuit import Circuit, VoltageSource, Transistor, Diode, Inductor, Capacitor, Resistor
from pwlsim.control import PWM
c = Circuit("buck").add(VoltageSource("Vin", "in", "0", value=48.0))
c.add(Transistor("S1", "in", "sw", gate="g", antiparallel=False)).add(Diode("D1", "0", "sw"))
c.add(Inductor("L1", "sw", "out", L=100e-6)).add(Capacitor("C1", "out", "0", C=1e-3)).add(Resistor("RL", "out", "0", R=5.0))
# ~30 s of wall time if not killed; small buffers so that it writes all along
simulate(c, t_end=20.0, dt=1e-6, controls=[PWM("g", 20e3, 0.5)], probes=["V(out)", "I(L1)"], out=sys.argv[1],
         settings={"buffer": 4096})
"""


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs SIGKILL (POSIX)")
def test_sigkill_mid_write_leaves_no_file_under_the_final_name(tmp_path):
    final = tmp_path / "long.h5"
    proc = subprocess.Popen([sys.executable, "-c", _KILL_SCRIPT, str(final)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    try:
        # wait until the temporary file is being filled with data (it starts as a
        # ~100-byte header; a cold numba cache delays the first rows by ~20 s)
        deadline = time.monotonic() + 120
        size = 0
        while time.monotonic() < deadline and proc.poll() is None:
            tmp = glob.glob(str(final) + ".tmp-*")
            size = os.path.getsize(tmp[0]) if tmp else 0
            if size > 200_000:
                break
            time.sleep(0.02)
        assert size > 200_000, "the run never wrote data: " + (proc.stderr.read().decode()[-2000:] if proc.poll() is not None else "")
        assert proc.poll() is None, "the run finished before it could be killed"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert not final.exists()
    with pytest.raises(ResultFileError):
        load_result(final)


@pytest.mark.skipif(not hasattr(signal, "SIGINT") or os.name != "posix", reason="POSIX signals")
def test_an_interrupt_after_the_kernels_last_return_is_not_lost(tmp_path):
    """SIGINT noted while the kernel runs is raised at its next return; one arriving
    after the last return (here from the event sink of the final chunk) was dropped."""
    from pwlsim import Interrupted

    def sink(events, config):
        os.kill(os.getpid(), signal.SIGINT)

    with pytest.raises(Interrupted):
        _run(out=tmp_path / "r.h5", event_sink=sink)
    assert os.listdir(tmp_path) == []  # noted before the file was finished: nothing written
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


@pytest.mark.skipif(not hasattr(signal, "SIGINT") or os.name != "posix", reason="POSIX signals")
def test_a_handler_an_event_sink_installs_during_the_run_stays(tmp_path):
    seen = []

    def mine(signum, frame):
        seen.append(signum)

    def sink(events, config):
        signal.signal(signal.SIGINT, mine)

    try:
        _run(event_sink=sink)
        assert signal.getsignal(signal.SIGINT) is mine  # not overwritten by the run's cleanup
        os.kill(os.getpid(), signal.SIGINT)
        assert seen == [signal.SIGINT]
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def test_a_streamed_run_without_stderr(tmp_path):
    # (sys.stderr None, as under pythonw or '2>&-': the write guard must not need it)
    code = ("import sys; sys.path.insert(0, %r); sys.stderr = None\n"
            "from helpers import buck\nfrom pwlsim import simulate\nfrom pwlsim.control import PWM\n"
            "simulate(buck(), t_end=1e-3, dt=1e-6, controls=[PWM('g', 20e3, 0.3)], out=%r)\nprint('ok')\n"
            % (os.path.dirname(__file__), str(tmp_path / "r.h5")))
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stderr[-2000:]
    assert load_result(tmp_path / "r.h5").stats["steps"] == 1000


_FULL_DISK = r"""
import os, signal, sys, threading, resource
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # (the limit then gives EFBIG, as a full disk gives ENOSPC)
from pwlsim import ResultFileError, simulate
from pwlsim._paths import bundled_file
from pwlsim.circuit import load_circuit

import h5py
import numpy as np

cf = load_circuit(bundled_file("buck.toml"))
simulate(cf.circuit, t_end=1e-4, dt=1e-6, controls=cf.controls)  # (numba's cache written before the limit)
opened = threading.Event()

def hold():  # another file, open in a daemon thread (never released): flushed at exit, not lost
    other = h5py.File(sys.argv[3], "w")
    other.create_dataset("y", shape=(0,), maxshape=(None,), chunks=(256,))
    other["y"].resize((1000,))
    other["y"][:] = np.arange(1000.0)
    other.attrs["note"] = "kept"
    opened.set()
    threading.Event().wait()

threading.Thread(target=hold, daemon=True).start()
opened.wait()
resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000))
caught = []

def work():
    try:
        simulate(cf.circuit, t_end=5e-3, dt=1e-6, controls=cf.controls, out=sys.argv[1], keep=False)
    except ResultFileError as exc:
        caught.append(str(exc))

if sys.argv[2] == "thread":
    th = threading.Thread(target=work)
    th.start()
    th.join()
else:
    work()
print(caught)
sys.exit(3)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="POSIX resource limits; glibc's on_exit")
@pytest.mark.parametrize("where", ["main", "thread"])
def test_a_full_disk_in_a_script_is_one_error_and_a_clean_exit(tmp_path, where):
    # A library caller that catches the error: h5py printed ~55 lines of tracebacks (in a
    # worker thread: the stderr muting is the main thread's) and the process crashed in
    # HDF5's exit handler (status 139) after the script had ended
    out, other = tmp_path / "r.h5", tmp_path / "other.h5"
    p = subprocess.run([sys.executable, "-c", _FULL_DISK, str(out), where, str(other)], capture_output=True,
                       text=True, timeout=300, env={**os.environ, "PWLSIM_CACHE_DIR": "off"})
    assert p.returncode == 3, (p.returncode, p.stderr[-2000:])
    assert "h5py" not in p.stderr and "Traceback" not in p.stderr, p.stderr[-2000:]
    (msg,) = eval(p.stdout)
    assert msg.startswith(f"cannot write '{out}'") and "File too large" in msg
    assert os.listdir(tmp_path) == ["other.h5"]
    with h5py.File(other, "r") as f:
        assert np.array_equal(f["y"][()], np.arange(1000.0))
        assert f.attrs["note"] == "kept"


@pytest.mark.parametrize("where, attr, value", [("signals", "names", 5), (None, "stats", "[1, 2]"),
                                                 (None, "devices", "[1]"), (None, "meta", "3")])
def test_damaged_layout_is_a_result_file_error(tmp_path, where, attr, value):
    """A file with the format tag whose parts have the wrong types is refused with
    ResultFileError (the CLI's one line), not a TypeError or AttributeError later."""
    p = tmp_path / "r.h5"
    _run().save(p)
    with h5py.File(p, "a") as f:
        (f[where] if where else f).attrs[attr] = value
    with pytest.raises(ResultFileError, match="damaged"):
        load_result(p)


@pytest.mark.parametrize("damage, what", [("nan", "non-finite"), ("inf", "non-finite"), ("swap", "t decreases")])
def test_times_that_are_not_finite_or_decrease_are_a_result_file_error(tmp_path, damage, what):
    """A file whose t holds a NaN (or decreases) loaded without complaint, and
    ``pwlsim info`` summarised it with exit 0."""
    p = tmp_path / "r.h5"
    _run().save(p)
    with h5py.File(p, "a") as f:
        t = f["t"][...]
        if damage == "swap":
            t[500], t[501] = t[501], t[500]
        else:
            t[500] = float(damage)
        f["t"][...] = t
    with pytest.raises(ResultFileError, match=f"damaged.*{what}"):
        load_result(p)


@pytest.mark.parametrize("path", [None, 5, ["r.h5"]])
def test_a_path_that_is_not_a_file_name_is_a_parameter_error(path):
    """load_result(None) raised a TypeError from os.fspath."""
    from pwlsim import ParameterError

    with pytest.raises(ParameterError, match="load_result: path must be a file name"):
        load_result(path)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="POSIX FIFOs and symbolic links")
def test_an_output_path_that_is_not_a_regular_file_is_refused(tmp_path):
    """The final rename replaced a symbolic link with a regular file and removed a FIFO
    (as root, ``out="/dev/null"`` would have removed /dev/null)."""
    from pwlsim.result import ResultWriter

    r = _run()
    target = tmp_path / "target.h5"
    target.write_bytes(b"kept")
    link = tmp_path / "link.h5"
    link.symlink_to(target)
    fifo = tmp_path / "fifo.h5"
    os.mkfifo(fifo)
    for p, kind in ((link, "a symbolic link"), (fifo, "a FIFO")):
        with pytest.raises(ResultFileError, match=f"exists and is {kind}.*, not a regular file"):
            r.save(p)
        with pytest.raises(ResultFileError, match=kind):
            _run(out=p)
    assert link.is_symlink() and target.read_bytes() == b"kept" and stat.S_ISFIFO(os.lstat(fifo).st_mode)
    # one that appears during the run: refused at the rename, the temporary file removed
    late = tmp_path / "late.h5"
    w = ResultWriter(late, r.signal_names, r.integral_names, r.device_names, r.meta)
    w.append_samples(r.t, r.signals, r.integrals)
    os.mkfifo(late)
    with pytest.raises(ResultFileError, match="a FIFO") as info:
        w.finish(r.stats, r.energy)
    assert not getattr(info.value, "hdf5_broken", False)
    w.abort()
    assert stat.S_ISFIFO(os.lstat(late).st_mode)
    assert sorted(os.listdir(tmp_path)) == ["fifo.h5", "late.h5", "link.h5", "target.h5"]
