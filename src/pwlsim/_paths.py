"""Locating bundled data: circuit and scenario files, device files, drive cycles."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["bundled_file", "repo_circuits_dir"]


def _resources():
    """``importlib.resources``, imported when package data is first read (it costs
    ~30 ms of every process start at import: zipfile, tempfile, ...)."""
    from importlib import resources

    return resources


def repo_circuits_dir():
    """The repository's ``circuits/`` folder when running from a source checkout, else None."""
    p = Path(__file__).resolve().parents[2] / "circuits"
    return p if p.is_dir() else None


def bundled_file(name, sub="circuits"):
    """Path of a bundled data file: ``circuits/NAME`` of the checkout, else package data.

    Package data (``pwlsim/data/SUB``) holds identical copies (a test checks it), so
    an installed wheel finds the same files.
    """
    if os.path.sep in name or "/" in name:
        return Path(name)
    repo = repo_circuits_dir()
    if sub == "circuits" and repo is not None and (repo / name).is_file():
        return repo / name
    return Path(str(_resources().files("pwlsim") / "data" / sub / name))
