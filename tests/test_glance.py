"""The front page's "At a glance" and the terminal summary name each claim with its verdict and
its deciding number (issue #28, item 2), and count verdicts in grammatical English."""

from __future__ import annotations

from pathlib import Path

from blfquad.report.content import (
    FAILS,
    HOLDS,
    PARTLY,
    UNTESTED,
    Reproduction,
    StudyOutput,
    Verdict,
    glance,
    glance_text,
    tally,
)
from blfquad.report.html import build_html
from blfquad.report.terminal import front_lines, terminal_summary

QUICK = "the run covers 20 s of the thesis's 64 s"
CLAIMS = [
    Verdict("the proposed controller (rsb) keeps the position errors inside their bounds", FAILS,
            "largest |e|/bound = 1.057 (z)", "ch. 3", "rsb inside its position bounds",
            "largest |e|/bound 1.06, z"),
    Verdict("SMC violates all three position bounds", HOLDS, "SMC |e|/bound: x 8.85",
            "ch. 3", "SMC leaves its x/y/z bounds", "|e|/bound x 8.85"),
    Verdict("the proposed controller (rsb) has lower RMS errors than SMC", UNTESTED,
            QUICK + "; the RMS over part of the mission is not the mission's RMS", "ch. 3",
            "rsb lower RMS than SMC", QUICK + "; the RMS over part of the mission ..."),
    Verdict("B1 lands on its drop point", UNTESTED, QUICK, "ch. 3", "B1 on target", QUICK),
    Verdict("SMC does not hold", FAILS, "x", "ch. 3", "second failing claim", "n 2"),
]


def test_tally_agrees_in_number():
    assert tally({FAILS: 2, HOLDS: 1, UNTESTED: 4}) == "1 holds, 2 do not hold, 4 not tested"
    assert tally({FAILS: 1, HOLDS: 3, PARTLY: 2}) == "3 hold, 2 hold partly, 1 does not hold"
    assert tally({}) == ""


def test_glance_names_each_claim_under_its_verdict_with_its_number():
    groups = glance(CLAIMS)
    assert [k for k, _, _ in groups] == [HOLDS, FAILS, UNTESTED]
    assert groups[0][1] == [("SMC leaves its x/y/z bounds", "|e|/bound x 8.85")]
    assert [n for n, _ in groups[1][1]] == ["rsb inside its position bounds",
                                            "second failing claim"]
    # not tested: named without a number, each distinct reason once
    assert groups[2][1] == [("rsb lower RMS than SMC", ""), ("B1 on target", "")]
    assert groups[2][2] == QUICK
    text = glance_text(CLAIMS)
    assert text.startswith("holds: SMC leaves its x/y/z bounds (|e|/bound x 8.85); "
                           "does not hold: rsb inside its position bounds (largest |e|/bound "
                           "1.06, z)")
    assert text.count(QUICK) == 1 and "2 does not hold" not in text


def test_a_claim_without_a_short_name_shows_the_claim_and_its_evidence():
    v = Verdict("the BLF keeps the errors inside", HOLDS, "largest |e|/bound = 0.5")
    assert glance_text([v]) == "holds: the BLF keeps the errors inside (largest |e|/bound = 0.5)"
    assert v.as_dict()["short"] == v.claim and v.as_dict()["number"] == v.evidence


def _rep(tmp_path: Path) -> Reproduction:
    s = StudyOutput("pipe", "Pipe", "", tmp_path / "pipe" / "thesis", 20.0, claims=CLAIMS,
                    reason="rsb ended at t = 0.07 s (bound violated)")
    rep = Reproduction(tmp_path, [s], quick=True)
    rep.front = front_lines(rep)
    return rep


def test_front_line_summary_and_page_name_the_claims(tmp_path):
    rep = _rep(tmp_path)
    assert rep.front == ["pipe [thesis values]: " + glance_text(CLAIMS)
                         + "; rsb ended at t = 0.07 s (bound violated)"]
    text = terminal_summary(rep, tables=False, width=100)
    assert "claims: 1 holds, 2 do not hold, 2 not tested" in text
    assert "rsb inside its position bounds" in text
    page = build_html(rep)
    glance_html = page[page.index('<section id="glance">'):]
    glance_html = glance_html[:glance_html.index("</section>")]
    assert glance_html.count('class="badge b-fails"') == 1  # one badge per verdict group
    assert "SMC leaves its x/y/z bounds (|e|/bound x 8.85)" in glance_html
    assert "claims: 1 holds, 2 do not hold, 2 not tested" in page
