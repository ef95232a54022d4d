"""pwlsim: a fixed-step piecewise-linear switched-circuit simulator for EV drivetrains."""

from ._errors import (
    AccuracyWarning,
    CircuitError,
    DeviceDataError,
    DriveCycleError,
    Interrupted,
    ParameterError,
    PwlsimError,
    ResultFileError,
    ScenarioError,
    SimulationError,
)

#: the package version (pyproject.toml reads it from here: one place, and no
#: ``importlib.metadata`` at import, which took ~30 ms of every process start)
__version__ = "0.1.0"

# The simulator and the result are imported on first use (PEP 562): ``import pwlsim``
# (and so the ``pwlsim`` command's own start, ``pwlsim.cli``) does not import numba, so a
# Ctrl-C during numba's half-second import reaches the command's handler ("pwlsim:
# interrupted", exit 130) instead of printing a traceback.
_LAZY = {"simulate": "._simulate", "SimSettings": "._simulate", "Result": ".result", "load_result": ".result"}


def __getattr__(name):
    where = _LAZY.get(name)
    if where is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(where, __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "__version__",
    "simulate",
    "SimSettings",
    "Result",
    "load_result",
    "PwlsimError",
    "CircuitError",
    "ParameterError",
    "SimulationError",
    "DeviceDataError",
    "ScenarioError",
    "DriveCycleError",
    "ResultFileError",
    "Interrupted",
    "AccuracyWarning",
]
