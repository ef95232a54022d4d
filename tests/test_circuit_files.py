"""The paper's two drivetrains as circuit files agree with the Python builders."""

import filecmp
from pathlib import Path

import numpy as np
import pytest

from pwlsim import simulate
from pwlsim.circuit import load_circuit
from pwlsim.scenario import load_scenario
from pwlsim.studies import build_conventional, build_dual_inverter

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", ["buck.toml", "conventional.toml", "dual_inverter.toml"])
def test_package_copies_are_identical(name):
    assert filecmp.cmp(ROOT / "circuits" / name, ROOT / "src" / "pwlsim" / "data" / "circuits" / name, shallow=False)


@pytest.mark.parametrize("name, build", [("conventional", build_conventional), ("dual_inverter", build_dual_inverter)])
def test_circuit_file_matches_python_builder(name, build):
    cf = load_circuit(ROOT / "circuits" / f"{name}.toml")
    sys_ = build(load_scenario())
    out = {}
    for key, circuit, controls in (("file", cf.circuit, cf.controls), ("python", sys_.circuit, sys_.controls)):
        r = simulate(circuit, t_end=0.02, dt=1e-6, controls=controls, probes=["I(Dfc)", "I(M.La)"], decimation=10)
        out[key] = r
    a, b = out["file"], out["python"]
    # identical up to the rounding of the values written in the file (6 digits)
    # (closed loop: the rounding of u_fc, i_q_ref and R_series in the file shifts the
    # start-up transient, where the controllers are at their limits, by up to ~2 A of
    # ~300 A; it has died out after 8 ms)
    assert np.max(np.abs(a["I(M.La)"] - b["I(M.La)"])) < 3.0  # [A]
    late = a.t > 0.008
    assert np.max(np.abs(a["I(M.La)"][late] - b["I(M.La)"][late])) < 0.1  # [A]
    assert np.mean(a["I(Dfc)"][-500:]) == pytest.approx(np.mean(b["I(Dfc)"][-500:]), rel=1e-3)
