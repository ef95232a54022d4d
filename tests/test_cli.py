"""The ``pwlsim`` command line: one-line errors with a non-zero exit for bad output
paths, valid JSON, and interrupts (SIGINT, SIGTERM) that stop a run cleanly."""

import glob
import json
import os
import signal
import stat
import subprocess
import sys
import time

import pytest

from pwlsim._paths import bundled_file
from pwlsim.cli import _finite_json, main

BUCK = str(bundled_file("buck.toml"))


def _err(capsys):
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


def test_simulate_into_a_directory_is_refused_before_the_run(tmp_path, capsys):
    assert main(["simulate", BUCK, "--t-end", "1e-3", "--out", str(tmp_path)]) == 2
    assert "is a directory" in _err(capsys)
    assert os.listdir(tmp_path) == []


def test_export_spice_into_a_directory_is_refused(tmp_path, capsys):
    assert main(["export-spice", BUCK, "--dt-max", "1e-7", "--out", str(tmp_path)]) == 2
    assert "is a directory" in _err(capsys)
    assert os.listdir(tmp_path) == [] and not glob.glob(str(tmp_path) + ".tmp-*")


@pytest.mark.parametrize("cmd", ["table4", "demo", "reproduce"])
def test_an_output_directory_that_is_a_file(tmp_path, capsys, cmd):
    f = tmp_path / "taken"
    f.write_text("x")
    args = [cmd, "--out", str(f)] + (["--quick"] if cmd == "reproduce" else [])
    assert main(args) == 2
    assert "cannot create the output directory" in _err(capsys)
    assert f.read_text() == "x"


def test_decimation_zero_is_an_error_not_the_default(tmp_path, capsys):
    assert main(["simulate", BUCK, "--t-end", "1e-3", "--decimation", "0", "--out", str(tmp_path / "r.h5")]) == 2
    assert "decimation" in _err(capsys)


def test_json_output_has_no_nan():
    doc = {"a": float("nan"), "b": [1.0, float("inf")], "c": {"d": -float("inf"), "e": 2}}
    assert _finite_json(doc) == {"a": None, "b": [1.0, None], "c": {"d": None, "e": 2}}


def test_info_of_an_incomplete_result_file(tmp_path, capsys):
    import h5py

    from pwlsim.result import FORMAT

    p = tmp_path / "part.h5"

    with h5py.File(p, "w") as f:
        f.attrs["format"] = FORMAT  # the tag, but none of the datasets
    assert main(["info", str(p)]) == 2
    assert "incomplete or damaged" in _err(capsys)


@pytest.mark.skipif(not hasattr(signal, "SIGTERM") or os.name != "posix", reason="POSIX signals")
@pytest.mark.parametrize(("sig", "code", "word"), [
    (signal.SIGINT, 130, "interrupted"), (signal.SIGINT, 130, "interrupted"), (signal.SIGINT, 130, "interrupted"),
    (signal.SIGTERM, 143, "terminated")])
def test_a_signal_mid_run_stops_it_and_writes_nothing(tmp_path, sig, code, word):
    """Signalled while it streams its result, the run stops at the next return of the
    kernel: exit 130 (SIGINT) or 143 (SIGTERM), one line on stderr, and neither the
    file nor its temporary file left. (A SIGINT landing in h5py's weakref callbacks
    was printed and dropped, and the run then finished and wrote its file; the
    parametrisation repeats it, since that happened in two of three tries.)"""
    out = tmp_path / "r.h5"
    # default SIGINT handling in the child, as from a terminal
    proc = subprocess.Popen([sys.executable, "-m", "pwlsim.cli", "simulate", BUCK, "--t-end", "20", "--dt", "1e-6",
                             "--no-progress", "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.default_int_handler))
    try:
        deadline = time.monotonic() + 120
        size = 0
        while time.monotonic() < deadline and proc.poll() is None:
            tmp = glob.glob(str(out) + ".tmp-*")
            size = os.path.getsize(tmp[0]) if tmp else 0
            if size > 200_000:
                break
            time.sleep(0.01)
        assert size > 200_000 and proc.poll() is None, proc.stderr.read().decode()[-2000:] if proc.poll() is not None else ""
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = err.decode().strip()
    assert proc.returncode == code, err
    assert err == f"pwlsim: {word}"
    assert os.listdir(tmp_path) == []


@pytest.mark.skipif(os.name != "posix", reason="POSIX resource limits")
def test_a_full_disk_mid_run_is_one_line_and_leaves_nothing(tmp_path):
    """A result file that cannot grow (here a 100 kB file-size limit) gave dozens of
    lines of h5py tracebacks and a crash at interpreter exit (exit 139)."""
    import resource

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000))

    out = tmp_path / "r.h5"
    p = subprocess.run([sys.executable, "-m", "pwlsim.cli", "simulate", BUCK, "--t-end", "5e-3", "--dt", "1e-6",
                        "--no-progress", "--out", str(out)], capture_output=True, text=True, preexec_fn=limit,
                       timeout=300, env={**os.environ, "PWLSIM_CACHE_DIR": "off"})
    assert p.returncode == 2, p.stderr[-2000:]
    err = p.stderr.strip()
    assert len(err.splitlines()) == 1 and err.startswith(f"pwlsim: error: cannot write '{out}'"), err[-2000:]
    assert "File too large" in err
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("flag, expected", [([], False), (["--specialise"], True)])
def test_simulate_passes_the_specialise_setting(tmp_path, monkeypatch, capsys, flag, expected):
    import pwlsim._simulate as S

    seen = {}
    real = S.simulate

    def spy(*args, settings=None, **kw):
        seen.update(settings or {})
        return real(*args, settings=dict(settings or {}, specialise=False), **kw)  # (no compile here)

    monkeypatch.setattr(S, "simulate", spy)
    assert main(["simulate", BUCK, "--t-end", "2e-4", "--out", str(tmp_path / "r.h5"), "--no-progress"] + flag) == 0
    assert seen.get("specialise") is expected


def test_simulate_into_an_empty_name_is_refused_before_the_run(capsys):
    assert main(["simulate", BUCK, "--t-end", "1e-3", "--out", ""]) == 2
    assert "give a file name" in _err(capsys)


def test_an_accuracy_warning_is_one_line(tmp_path, capsys):
    """A run whose energy audit fails prints each AccuracyWarning as one stderr line (a
    1e-22 F capacitor: the audit's and the time constants' warnings)."""
    text = open(BUCK).read()
    assert "C = 470e-6" in text
    f = tmp_path / "stiff.toml"
    f.write_text(text.replace("C = 470e-6", "C = 1e-22"))
    assert main(["simulate", str(f), "--t-end", "1e-4", "--out", str(tmp_path / "s.h5")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(ln.startswith("pwlsim: ") and "not to be trusted" in ln for ln in err)
    assert sorted(ln.split()[1] for ln in err) == ["the", "this"]  # the energy audit, this circuit's time constants


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="POSIX FIFOs and symbolic links")
@pytest.mark.parametrize("cmd", ["simulate", "export-spice"])
def test_an_output_file_that_is_a_link_a_fifo_or_the_input_is_refused(tmp_path, capsys, cmd):
    """The atomic rename replaced whatever had the output's name (a symbolic link, a
    FIFO; as root --out /dev/null); and --out circuit.toml overwrote the circuit file."""
    circuit = tmp_path / "circuit.toml"
    circuit.write_text(open(BUCK).read())
    before = circuit.read_text()
    target = tmp_path / "target.out"
    target.write_text("kept")
    link = tmp_path / "link.out"
    link.symlink_to(target)
    fifo = tmp_path / "fifo.out"
    os.mkfifo(fifo)
    opts = ["--t-end", "1e-4"] + (["--dt-max", "1e-7"] if cmd == "export-spice" else ["--no-progress"])
    for out, words in ((circuit, "is the input file"), (link, "is a symbolic link"), (fifo, "is a FIFO")):
        assert main([cmd, str(circuit), *opts, "--out", str(out)]) == 2
        err = _err(capsys)
        assert err.startswith("pwlsim: error: ") and words in err, err
    assert circuit.read_text() == before and link.is_symlink() and target.read_text() == "kept"
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert sorted(os.listdir(tmp_path)) == ["circuit.toml", "fifo.out", "link.out", "target.out"]


def test_every_warning_is_one_line(tmp_path, monkeypatch, capsys):
    """An unwritable configuration cache's RuntimeWarning took two lines (Python's
    format: the file and line, then the source line that issued it)."""
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    monkeypatch.setenv("PWLSIM_CACHE_DIR", str(blocker / "cache"))  # (a directory inside a file)
    assert main(["simulate", BUCK, "--t-end", "1e-4", "--no-progress", "--out", str(tmp_path / "r.h5")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pwlsim: warning: configuration cache not written to "), err
    # another library's warning: one line too, with its category and origin
    import warnings

    from pwlsim.cli import _show_warning

    _show_warning(UserWarning("something\n  odd"), UserWarning, "/x/y/lib.py", 12)
    assert capsys.readouterr().err == "pwlsim: warning: something odd (UserWarning, lib.py:12)\n"
    assert warnings.showwarning is not _show_warning  # (main put Python's back)


@pytest.mark.parametrize("scenario", ["missing.toml", "bad.toml"])
def test_reproduce_with_a_bad_scenario_makes_no_output_directory(tmp_path, capsys, scenario):
    """The output directory was made before the scenario was loaded: a missing or bad
    scenario left an empty one behind."""
    (tmp_path / "bad.toml").write_text("unknown_key = 1\n")
    out = tmp_path / "out" / "nested"
    assert main(["reproduce", "--quick", "--scenario", str(tmp_path / scenario), "--out", str(out)]) == 2
    assert _err(capsys).startswith("pwlsim: error: ")
    assert not (tmp_path / "out").exists()


def test_a_ctrl_c_during_the_numba_import_is_one_line(tmp_path):
    """``import pwlsim`` (the command's own start) imports no numba: an interrupt
    while ``simulate`` imports it (half a second of every cold start) is the command's
    one line and exit 130, not a traceback (the package imported the simulator, and
    with it numba, before the command's handler was in place)."""
    out = tmp_path / "r.h5"
    code = f"""
import sys
class _Stop:  # Ctrl-C as numba's import begins
    def find_spec(self, name, path=None, target=None):
        if name == "numba":
            raise KeyboardInterrupt
        return None
sys.meta_path.insert(0, _Stop())
import pwlsim.cli
sys.exit(pwlsim.cli.main(["simulate", {BUCK!r}, "--t-end", "1e-4", "--no-progress", "--out", {str(out)!r}]))
"""
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert (p.returncode, p.stderr) == (130, "pwlsim: interrupted\n")
    assert os.listdir(tmp_path) == []


def test_the_package_names_resolve_on_first_use():
    """The lazily imported names are the modules' own objects, and listed."""
    import pwlsim
    from pwlsim._simulate import SimSettings, simulate
    from pwlsim.result import Result, load_result

    assert (pwlsim.simulate, pwlsim.SimSettings, pwlsim.Result, pwlsim.load_result) == (
        simulate, SimSettings, Result, load_result)
    assert set(pwlsim.__all__) <= set(dir(pwlsim))
    code = "import sys, pwlsim.cli; print(sorted({'numba', 'numpy', 'scipy', 'h5py'} & set(sys.modules)))"
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.stdout.strip() == "[]", p.stdout + p.stderr
    with pytest.raises(AttributeError, match="no_such_name"):
        pwlsim.no_such_name  # noqa: B018
