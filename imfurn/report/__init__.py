"""Figures and the demo: the top of the pipeline, which may use every stage below it.

- :mod:`~imfurn.report.demo`: teach, model, plan, execute and store for each kind, with an
  HTML report (``imfurn demo``);
- :mod:`~imfurn.report.teaching`: a teaching session seen from above;
- :mod:`~imfurn.report.board`: the front-board selection over the after image;
- :mod:`~imfurn.report.plan`: a plan's top view with clearance and C along it.
"""

from imfurn.report.plan import check_figure_path, plan_figure

__all__ = ["check_figure_path", "plan_figure"]
