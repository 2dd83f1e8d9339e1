"""Pictures of a run: four-panel comparison frames and trajectory plots.

Matplotlib is imported only when a plot is drawn.
"""

from ._panels import four_panel
from ._plot import plot_trajectory

__all__ = ["four_panel", "plot_trajectory"]
