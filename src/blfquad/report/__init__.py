"""The report: renders what it is given (studies' tables, verdicts, figures, 3D scenes, the
thesis package's sections) as the self-contained ``report.html`` and as terminal text; it flies
nothing.

:func:`build_html` / :func:`write_report` make the page of a :class:`Reproduction`;
:func:`mission_scene` is a mission's 3D view; :func:`plot_joint_torques` draws a manipulator's
inputs; :func:`terminal_summary` is the text ``blfquad reproduce`` prints.  The HTML is built
with the few helpers of :mod:`blfquad.report.markup` (escaping in one place).

The names that fly and decide (``reproduce``, ``manipulator_claims``, ``mission_claims``,
``STUDY_ORDER``, ``QUICK_DURATIONS``) live in :mod:`blfquad.thesis`; they stay importable from
here, loaded on first use, for code written before the move.
"""

import importlib

from .content import Reproduction, StudyOutput, Verdict
from .figures import plot_joint_torques
from .html import build_html, mission_scene, write_report
from .terminal import study_text, terminal_summary

#: names that moved to the thesis package (PEP 562: imported on first use, never by report)
_MOVED = {"reproduce": "reproduce", "STUDY_ORDER": "reproduce", "QUICK_DURATIONS": "reproduce",
          "manipulator_claims": "claims", "mission_claims": "claims"}

__all__ = ["QUICK_DURATIONS", "Reproduction", "STUDY_ORDER", "StudyOutput", "Verdict",  # noqa: F822
           "build_html", "manipulator_claims", "mission_claims", "mission_scene",
           "plot_joint_torques", "reproduce", "study_text", "terminal_summary", "write_report"]


def __getattr__(name: str):
    if name in _MOVED:
        return getattr(importlib.import_module(f"blfquad.thesis.{_MOVED[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
