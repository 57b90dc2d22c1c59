"""HTML/PNG/CSV report of a pipeline build, reproducing the figure types of Al-Jiboory et al. (2017).

``write_report(build_result, out_dir)`` writes ``index.html`` with Figs. 4-6, 7/8 (interpolation at dropped
points), 14-16 and 17/19 (full vs reduced order) on the build's own data, plus the sweep and Tables 2-3 as CSV.
matplotlib is used through :class:`matplotlib.figure.Figure` on Agg canvases only (no pyplot, no display).
"""

from .writer import write_report

__all__ = ["write_report"]
