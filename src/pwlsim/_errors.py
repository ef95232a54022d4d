"""Exception hierarchy of pwlsim.

Every error raised for bad input is a subclass of :class:`PwlsimError`, and its
message names the component, parameter, file or key at fault, so that the CLI can
print it as one line and exit with code 2.
"""

__all__ = [
    "PwlsimError",
    "CircuitError",
    "ParameterError",
    "SimulationError",
    "DeviceDataError",
    "ScenarioError",
    "DriveCycleError",
    "ResultFileError",
    "Interrupted",
]


class PwlsimError(Exception):
    """Base class of every error pwlsim raises on purpose."""


class ParameterError(PwlsimError, ValueError):
    """A parameter is out of range, non-finite or of the wrong type."""


class CircuitError(PwlsimError, ValueError):
    """The circuit description is invalid (names, topology, TOML syntax)."""


class SimulationError(PwlsimError, RuntimeError):
    """The simulation met a physically inconsistent situation at run time.

    Examples: a switch opening that interrupts an inductor current with no
    free-wheeling path, or diodes chattering without a consistent configuration.
    """


class DeviceDataError(PwlsimError, ValueError):
    """A device (power module) data file or loss table is malformed."""


class ScenarioError(PwlsimError, ValueError):
    """A scenario file is malformed or asks for an impossible operating point."""


class DriveCycleError(PwlsimError, ValueError):
    """A drive-cycle file is malformed."""


class ResultFileError(PwlsimError, OSError):
    """A result file cannot be read or written."""


class AccuracyWarning(UserWarning):
    """A finished run whose own checks say its numbers cannot be trusted.

    Issued by :func:`pwlsim.simulate` when the energy audit does not balance
    (``|relative_residual| > 1e-3``; the studies' runs reach 1e-13 to 1e-9): the loss
    integrals (Simpson's rule per sub-step) or the states are inaccurate, typically
    because of time constants shorter than the step or values many orders of magnitude
    apart, which double precision cannot resolve; and when the eigenvalues' rounding
    error, about eps max|lambda| per configuration, is above 1e-3 of a slow mode over
    the run (``pwlsim._simulate.MODE_ERROR_WARN``), which the audit does not see.
    Issued by the drive-cycle study (:func:`pwlsim.studies.run_cycle`) when its
    battery / FC-voltage fixed point ends unconverged.
    """


class Interrupted(KeyboardInterrupt):
    """A run stopped by SIGINT (Ctrl-C) or SIGTERM; ``signum`` says which.

    :func:`pwlsim.simulate` notes these signals while the kernel runs and raises
    this between kernel calls, after which nothing is written (a streamed result
    file is removed). A subclass of :class:`KeyboardInterrupt`, as Ctrl-C is.
    """

    def __init__(self, signum):
        super().__init__(signum)
        self.signum = signum
