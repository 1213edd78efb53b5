"""The report: renders what it is given (studies' tables, verdicts, figures, 3D scenes, the
thesis package's sections) as the self-contained ``report.html`` and as terminal text; it flies
nothing.

:func:`build_html` / :func:`write_report` make the page of a :class:`Reproduction`;
:func:`mission_scene` is a mission's 3D view; :func:`plot_joint_torques` draws a manipulator's
inputs; :func:`terminal_summary` is the text ``blfquad reproduce`` prints.  The HTML is built
with the few helpers of :mod:`blfquad.report.markup` (escaping in one place).

The names that fly and decide (``reproduce``, ``manipulator_claims``, ``mission_claims``,
``STUDY_ORDER``, ``QUICK_DURATIONS``) live in :mod:`blfquad.thesis` (``reproduce`` also as
``blfquad.reproduce``).
"""

from .content import Reproduction, StudyOutput, Verdict
from .figures import plot_joint_torques
from .html import build_html, mission_scene, write_report
from .terminal import study_text, terminal_summary

__all__ = ["Reproduction", "StudyOutput", "Verdict", "build_html", "mission_scene",
           "plot_joint_torques", "study_text", "terminal_summary", "write_report"]

