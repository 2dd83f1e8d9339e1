"""Pictures of a run: four-panel comparison frames, trajectory plots and evaluation reports.

Matplotlib is imported only when a plot is drawn.
"""

from ._panels import four_panel
from ._plot import plot_trajectory
from ._report import write_report

__all__ = ["four_panel", "plot_trajectory", "write_report"]
