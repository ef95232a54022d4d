"""Atomic study outputs: a failed write keeps the previous file and leaves no temporary file."""

import json
import os
import stat

import pytest

from pwlsim._atomic import atomic_path, savefig_atomic, write_json_atomic, write_text_atomic


class _Boom:
    """Serialises to nothing: json.dump has written part of the document when it hits this."""


def _fail(o):
    raise RuntimeError("serialiser failed midway")


def test_json_failure_midway_keeps_previous_file(tmp_path):
    p = tmp_path / "table4.json"
    write_json_atomic(p, {"a": 1})
    before = p.read_bytes()
    # a large prefix is written (and flushed in chunks) before the object that fails
    doc = {"big": list(range(200_000)), "z": _Boom()}
    with pytest.raises(RuntimeError, match="midway"):
        write_json_atomic(p, doc, indent=2, default=_fail)
    assert p.read_bytes() == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["table4.json"]


def test_text_write_failure_keeps_previous_file(tmp_path, monkeypatch):
    p = tmp_path / "REPORT.md"
    p.write_text("old report")

    class Half:
        def __init__(self, f):
            self.f = f

        def __enter__(self):
            return self

        def __exit__(self, *a):
            self.f.close()

        def write(self, s):
            self.f.write(s[: len(s) // 2])
            self.f.flush()
            raise OSError(27, "File too large")

    import builtins

    real_open = builtins.open
    monkeypatch.setattr(builtins, "open", lambda *a, **k: Half(real_open(*a, **k)))
    with pytest.raises(OSError, match="too large"):
        write_text_atomic(p, "new report " * 1000)
    monkeypatch.undo()
    assert p.read_text() == "old report"
    assert [x.name for x in tmp_path.iterdir()] == ["REPORT.md"]


def test_success_replaces_and_keeps_extension(tmp_path):
    p = tmp_path / "fig.json"
    seen = []
    with atomic_path(p) as tmp:
        seen.append(tmp)
        assert tmp.parent == tmp_path and tmp.suffix == ".json" and tmp != p
        tmp.write_text("{}")
    assert json.loads(p.read_text()) == {} and not seen[0].exists()
    write_text_atomic(p, "x")
    assert p.read_text() == "x"


def test_savefig_failure_keeps_previous_figure(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = tmp_path / "fig5.png"
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    savefig_atomic(fig, p, dpi=50)
    before = p.read_bytes()
    assert before[:8] == b"\x89PNG\r\n\x1a\n"  # format from the extension, not the temp name
    with pytest.raises(Exception):
        savefig_atomic(fig, p, dpi=50, metadata={"Software": object()})  # fails while encoding
    plt.close(fig)
    assert p.read_bytes() == before
    assert [x.name for x in tmp_path.iterdir()] == ["fig5.png"]


def test_study_writes_table4_atomically(tmp_path, monkeypatch):
    """run_table4 leaves the previous table4.json intact when serialising fails midway."""
    from pwlsim.studies import _table4

    out = tmp_path / "t4"
    out.mkdir()
    (out / "table4.json").write_text('{"previous": true}')
    real = _table4.write_json_atomic

    def failing(path, obj, **kw):
        kw["default"] = _fail
        obj = dict(obj, zz_unserialisable=_Boom())
        return real(path, obj, **kw)

    monkeypatch.setattr(_table4, "write_json_atomic", failing)
    with pytest.raises(RuntimeError, match="midway"):
        _table4.run_table4(out)
    assert json.loads((out / "table4.json").read_text()) == {"previous": True}
    assert [x.name for x in out.iterdir()] == ["table4.json"]


def test_a_failed_write_names_the_file_asked_for(tmp_path):
    """A full disk fails in write(), whose OSError names no file; an unwritable directory
    fails in open() on the temporary name. Either way the error names the final path
    (the CLI prints it)."""
    import errno

    p = tmp_path / "out.txt"
    with pytest.raises(OSError) as info:
        with atomic_path(p):
            raise OSError(errno.ENOSPC, "No space left on device")
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(p)
    with pytest.raises(OSError) as info:
        with atomic_path(p) as tmp:
            raise PermissionError(errno.EACCES, "Permission denied", str(tmp))
    assert isinstance(info.value, PermissionError) and info.value.filename == str(p)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="POSIX FIFOs and symbolic links")
def test_an_existing_path_that_is_not_a_regular_file_is_refused(tmp_path):
    """The rename replaced whatever had the output's name: a symbolic link became a
    regular file, a FIFO (or, as root, a device such as /dev/null) was removed."""
    from pwlsim import ResultFileError

    target = tmp_path / "target.json"
    target.write_text("target")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    for p, kind in ((link, "a symbolic link"), (fifo, "a FIFO")):
        with pytest.raises(ResultFileError, match=f"exists and is {kind}.*, not a regular file"):
            write_text_atomic(p, "new")
        with pytest.raises(ResultFileError, match=kind):
            write_json_atomic(p, {"a": 1})
    assert link.is_symlink() and target.read_text() == "target"
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    # one that appears while the file is written: refused before the rename, no temporary file left
    late = tmp_path / "late.json"
    with pytest.raises(ResultFileError, match="a FIFO"):
        with atomic_path(late) as tmp:
            tmp.write_text("x")
            os.mkfifo(late)
    assert stat.S_ISFIFO(os.lstat(late).st_mode)
    assert sorted(x.name for x in tmp_path.iterdir()) == ["fifo.json", "late.json", "link.json", "target.json"]
    # a regular file is replaced as before
    write_text_atomic(target, "new")
    assert target.read_text() == "new"
