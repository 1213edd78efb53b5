"""The thesis's reproduction: its studies (flown in both readings of
:mod:`blfquad.studies.readings`), its claims and their rules, its maps and chapter studies, flown
and decided here and handed to :mod:`blfquad.report` to render.

:func:`reproduce` (``blfquad reproduce``; in :mod:`~blfquad.thesis.reproduction`) flies the
studies and writes the results folder;
:mod:`~blfquad.thesis.claims` states the thesis's claims with verdicts from a run;
:mod:`~blfquad.thesis.map_chapter3` and :mod:`~blfquad.thesis.map_chapter4` are the two
reproducibility maps (campaigns over the generic :mod:`blfquad.campaigns`);
:mod:`~blfquad.thesis.chapter4`, :mod:`~blfquad.thesis.baselines` and
:mod:`~blfquad.thesis.future_work` are the report's optional sections, flown and decided.
This package sits above ``campaigns``, ``studies`` and ``report`` and below ``cli``.
"""

from .._lazy import lazy_exports

# Imported on first use (PEP 562), as the top-level package's API: the command line reads
# ``thesis.cli`` to list ``reproduce`` beside the other commands without importing the studies,
# the report and SciPy that the reproduction needs.
_WHERE = {"manipulator_claims": ".claims", "mission_claims": ".claims",
          "QUICK_DURATIONS": ".reproduction", "STUDY_ORDER": ".reproduction",
          "reproduce": ".reproduction"}

__all__ = sorted(_WHERE)
__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
