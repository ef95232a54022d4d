"""The paper's studies: Fig. 5, Fig. 6 (analytic and simulated), drive-cycle tier (Table 4, Fig. 7)."""

from ._cycle import SYSTEMS, CycleResult, SystemCycle, eq19_efficiency, run_cycle, time_weights
from ._cycle_switching import cycle_references, run_cycle_switching
from ._fig6_analytic import PAPER_FIG6_RATIO, analytic_point_losses, fig6_analytic, ratio_sweep
from ._fig5 import count_levels, phase_metrics, run_fig5
from ._fig6 import fig6_point, run_fig6
from ._fig7 import run_fig7
from ._lossmap import DEFAULT_GRID, LossMap, LossMapGrid, LossMapSettings, run_loss_map  # noqa: F401  (issue 5 tier b)
from ._systems import DriveSystem, build_conventional, build_dual_inverter
from ._table4 import PAPER_TABLE4, run_table4, table4_numbers

__all__ = [
    "run_fig5",
    "run_fig6",
    "fig6_point",
    "count_levels",
    "phase_metrics",
    "DriveSystem",
    "build_conventional",
    "build_dual_inverter",
    "SYSTEMS",
    "CycleResult",
    "SystemCycle",
    "run_cycle",
    "eq19_efficiency",
    "time_weights",
    "PAPER_TABLE4",
    "run_table4",
    "table4_numbers",
    "run_fig7",
    "PAPER_FIG6_RATIO",
    "analytic_point_losses",
    "ratio_sweep",
    "fig6_analytic",
    "run_cycle_switching",
    "cycle_references",
]
