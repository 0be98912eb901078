"""HTML reports (layer L8): the only part of the toolkit that imports Jinja2 and matplotlib."""

from .render import metrics_document, render_report, summary_rows
from .study import DEFAULT_SCENARIOS, STUDIES, Study, run_study

__all__ = ["run_study", "render_report", "metrics_document", "summary_rows", "Study",
           "DEFAULT_SCENARIOS", "STUDIES"]
