"""Monte Carlo robustness campaigns: local processes by default, a Dask cluster optionally.

A campaign (:mod:`~blfquad.campaigns.spec`, a TOML file) samples payload masses and centres of
mass, winds and gusts, initial errors, sensor noise and gains (the parameters of
:mod:`~blfquad.campaigns.parameters`, drawn from the distributions of
:mod:`~blfquad.campaigns.distributions`) from one campaign seed and flies every sampled run with
every controller through the compiled engine; the :mod:`~blfquad.campaigns.runner` writes one
Parquet row per flight in atomic chunks and resumes an interrupted campaign;
:mod:`~blfquad.campaigns.summary` turns the table into rates with Wilson intervals, worst cases
and figures.

Four runs of the packaged pipe campaign, shortened to 2 s, flown in this process into a
temporary folder (``run_campaign(campaign, "results/campaigns/pipe")`` flies on every core and
keeps the results):

>>> import tempfile
>>> from blfquad.campaigns import load_campaign, run_campaign, summarize
>>> from blfquad.campaigns.runner import InProcessExecutor
>>> campaign = load_campaign("pipe", changes={"runs": 4, "controllers": ["rsb"]},
...                          overrides={"duration": 2.0})
>>> with tempfile.TemporaryDirectory() as out:
...     report = run_campaign(campaign, out, executor=InProcessExecutor(), progress=False)
>>> report.complete, report.flown, report.table.num_rows
(True, 4, 4)
>>> summarize(report.table)["controllers"]["rsb"]["flights"]
4
"""

import importlib

_EXPORTS = {
    "runner": ["CampaignError", "CampaignReport", "LocalExecutor", "ResultStore", "Task",
               "read_results", "run_campaign"],
    "distributions": ["parse_distribution_text"],
    "parameters": ["PARAMETERS"],
    "spec": ["Campaign", "CampaignFile", "load_campaign", "packaged_campaigns", "run_seed"],
    "summary": ["format_summary", "summarize", "wilson_interval", "write_figures"],
}
_WHERE = {name: mod for mod, names in _EXPORTS.items() for name in names}
__all__ = sorted(_WHERE)


def __getattr__(name):  # lazy, so that worker processes do not import matplotlib
    if name in _WHERE:
        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
