"""Fig. 7 of the paper: EPA cycle speeds and drivetrain loss power of both systems (analytic tier)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._atomic import savefig_atomic, write_json_atomic
from ..scenario import Scenario, load_scenario
from ._cycle import SYSTEMS, run_cycle

__all__ = ["run_fig7"]

_TITLES = {"highway": "EPA highway (HWFET)", "urban": "EPA urban (UDDS)"}
_NAMES = {"dual_inverter": "dual inverter", "conventional": "conventional (boosted)"}


def run_fig7(out_dir, scenario: Scenario | None = None) -> dict:
    """Write ``fig7.png`` and ``fig7.json`` into `out_dir`.

    Upper row: vehicle speed of the highway and urban cycles [km/h]; lower row:
    drivetrain loss power (eq. 10 dual, eq. 11 conventional) [kW] over time [s],
    both systems, in the scenario's readings.

    Returns
    -------
    dict
        The content of ``fig7.json``: per cycle ``t_s``, ``v_kmh``,
        ``P_loss_W`` per system, mean loss power and loss energy per system.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sc = load_scenario() if scenario is None else scenario
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    data = {"readings": sc.readings.to_dict(), "fc_limited": sc.supervisor.fc_limited, "cycles": {}}
    fig, ax = plt.subplots(2, 2, figsize=(11, 6.5), sharex="col", constrained_layout=True)
    for j, c in enumerate(("highway", "urban")):
        r = run_cycle(sc, c)
        v_kmh = r.v * 3.6
        d = {"cycle": r.cycle.name, "t_s": r.t.tolist(), "v_kmh": v_kmh.tolist(), "P_loss_W": {},
             "mean_loss_W": {}, "loss_energy_Wh": {}}
        ax[0, j].plot(r.t, v_kmh, color="k", lw=1.0, label="vehicle speed")
        ax[0, j].set_title(_TITLES[c])
        ax[0, j].set_ylabel("speed [km/h]")
        ax[0, j].legend(loc="upper right", fontsize=8)
        ax[0, j].grid(alpha=0.3)
        for s, col, z in zip(SYSTEMS, ("tab:blue", "tab:red"), (3, 2)):
            P = r[s].P_loss
            d["P_loss_W"][s] = np.asarray(P).tolist()
            d["mean_loss_W"][s] = float(r.integral(P) / r.cycle.duration)
            d["loss_energy_Wh"][s] = float(r.integral(P) / 3600.0)
            ax[1, j].plot(r.t, P / 1e3, color=col, lw=0.9, zorder=z, label=f"{_NAMES[s]} ({d['loss_energy_Wh'][s]:.0f} Wh)")
        ax[1, j].set_xlabel("time [s]")
        ax[1, j].set_ylabel("drivetrain loss [kW]")
        ax[1, j].legend(loc="upper right", fontsize=8)
        ax[1, j].grid(alpha=0.3)
        data["cycles"][c] = d
    fig.suptitle("Drivetrain power loss in EPA cycles (analytic, eqs. 10-11; readings: "
                 + ", ".join(f"{k}={v}" for k, v in sc.readings.to_dict().items() if k in
                             ("motor_current", "m_cos_phi", "boost_ripple")) + ")", fontsize=9)
    savefig_atomic(fig, out / "fig7.png", dpi=130)
    plt.close(fig)
    write_json_atomic(out / "fig7.json", data)
    return data
