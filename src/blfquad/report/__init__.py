"""``blfquad reproduce``: the thesis's studies end to end, as a report a person can read.

:func:`reproduce` runs the studies and writes the results folder; :func:`write_report` /
:func:`build_html` make the self-contained ``report.html``; :func:`manipulator_claims` /
:func:`mission_claims` state the thesis's claims with verdicts from a run; :func:`plot_joint_torques` draws a manipulator's inputs.
"""

from .claims import Verdict, manipulator_claims, mission_claims
from .figures import plot_joint_torques
from .html import build_html, mission_scene, write_report
from .reproduce import QUICK_DURATIONS, STUDY_ORDER, Reproduction, reproduce, terminal_summary

__all__ = ["QUICK_DURATIONS", "STUDY_ORDER", "Reproduction", "Verdict", "build_html",
           "manipulator_claims", "mission_claims", "mission_scene", "plot_joint_torques",
           "reproduce", "terminal_summary", "write_report"]
