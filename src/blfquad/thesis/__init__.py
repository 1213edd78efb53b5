"""The thesis's reproduction: its studies (flown in both readings of
:mod:`blfquad.studies.readings`), its claims and their rules, its maps and chapter studies, flown
and decided here and handed to :mod:`blfquad.report` to render.

:func:`reproduce` (``blfquad reproduce``) flies the studies and writes the results folder;
:mod:`~blfquad.thesis.claims` states the thesis's claims with verdicts from a run;
:mod:`~blfquad.thesis.map_chapter3` and :mod:`~blfquad.thesis.map_chapter4` are the two
reproducibility maps (campaigns over the generic :mod:`blfquad.campaigns`);
:mod:`~blfquad.thesis.chapter4`, :mod:`~blfquad.thesis.baselines` and
:mod:`~blfquad.thesis.future_work` are the report's optional sections, flown and decided.
This package sits above ``campaigns``, ``studies`` and ``report`` and below ``cli``.
"""

from .claims import manipulator_claims, mission_claims
from .reproduce import QUICK_DURATIONS, STUDY_ORDER, reproduce

__all__ = ["QUICK_DURATIONS", "STUDY_ORDER", "manipulator_claims", "mission_claims",
           "reproduce"]
