"""Every paper experiment's outcome and measured numbers are the ones stated in
experiments/paper/reproduction.md, so regenerating the table cannot re-baseline it silently."""

import math
import re

import pytest
from paths import PAPER, REPRODUCTION

from nlmpc_mj.config.experiments import list_experiments
from nlmpc_mj.studies.reproduce import evaluate_claims, reproduction_markdown

NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?")
REL_TOL = 0.01
"""Relative tolerance on a measured number: 1%, well above a solver tolerance's effect on the closed loop."""
ABS_TOL = 1e-5
"""Absolute tolerance: below it a number is at the solver's noise floor (final errors of 1e-7 m and less)."""


@pytest.fixture(scope="module")
def claims(paper_run):
    """The claims judged from every paper experiment (the session's shared default runs)."""
    stems = sorted(n.split("/", 1)[1] for n in list_experiments() if n.startswith("paper/"))
    assert stems == sorted(p.stem for p in PAPER.glob("*.toml"))
    return evaluate_claims({stem: paper_run(stem) for stem in stems})


def committed_rows() -> list[tuple[str, str, str, str]]:
    """(fig, claim, measured, outcome) of each row of the committed table."""
    rows = []
    for line in REPRODUCTION.read_text().splitlines():
        cells = [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line)[1:-1]]
        if len(cells) == 4 and cells[3] in ("reproduced", "differs"):
            rows.append((cells[0], cells[1], cells[2], cells[3]))
    return rows


def last_digit(text: str) -> float:
    """One unit in the last printed digit of a number ("0.1785" -> 1e-4, "3.9e-04" -> 1e-5, "200" -> 1)."""
    mantissa, _, exponent = text.lower().partition("e")
    decimals = len(mantissa.partition(".")[2])
    return 10.0 ** (-decimals + (int(exponent) if exponent else 0))


def test_outcomes_match_the_committed_table(claims):
    measured = [(c.figure, c.claim, "reproduced" if c.reproduced else "differs") for c in claims]
    assert measured == [(f, claim, outcome) for f, claim, _, outcome in committed_rows()]


def test_the_measured_numbers_match_the_committed_table(claims):
    """Each number of each 'measured' cell (errors, settling and tracking times, peaks, QP failure counts)
    within 1%, one unit of its last printed digit, or 1e-5 of the committed value."""
    committed = committed_rows()
    assert len(committed) == len(claims) == 17
    for claim, (_, _, text, _) in zip(claims, committed, strict=True):
        fresh = NUMBER.findall(claim.measured)
        old = NUMBER.findall(text)
        assert len(fresh) == len(old), (claim.claim, claim.measured, text)
        assert NUMBER.sub("#", claim.measured) == NUMBER.sub("#", text)  # the same words around them
        for new, was in zip(fresh, old, strict=True):
            tolerance = max(REL_TOL * abs(float(was)), last_digit(was), ABS_TOL)
            assert math.isclose(float(new), float(was), abs_tol=tolerance), (claim.claim, new, was)


def test_the_committed_table_is_the_rendered_claims(claims):
    """Outside the rows (compared above, number by number) the table is what `nlmpc-mj reproduce` writes:
    heading, thresholds (0.01 m, 0.02 rad, 5%), column heads and the count of reproduced claims."""
    rendered = reproduction_markdown(claims, "nlmpc-mj reproduce").splitlines()
    committed = REPRODUCTION.read_text().splitlines()
    assert len(rendered) == len(committed)
    for new, old in zip(rendered, committed, strict=True):
        if not old.endswith(("| reproduced |", "| differs |")):
            assert new == old
    assert "position error <= 0.01 m and heading error <= 0.02 rad" in committed[2]
    assert "14 of 17 claims reproduced." in committed


def test_the_key_results(claims):
    by_claim = {c.claim: c.reproduced for c in claims}
    assert by_claim["constant weighting leaves a steady offset in y"]
    assert by_claim["exponential weights (factor 2): no offset"]
    assert by_claim["exponential weights track the circle after about 1 s"]
