"""Every paper experiment's outcome is the one stated in experiments/paper/reproduction.md."""

import re

import pytest
from paths import REPRODUCTION as COMMITTED

from nlmpc_mj.studies.reproduce import evaluate_claims, run_paper


@pytest.fixture(scope="module")
def claims():
    return evaluate_claims(run_paper())


def committed_outcomes() -> list[tuple[str, str, str]]:
    rows = []
    for line in COMMITTED.read_text().splitlines():
        cells = [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line)[1:-1]]
        if len(cells) == 4 and cells[3] in ("reproduced", "differs"):
            rows.append((cells[0], cells[1], cells[3]))
    return rows


def test_outcomes_match_the_committed_table(claims):
    measured = [(c.figure, c.claim, "reproduced" if c.reproduced else "differs") for c in claims]
    assert measured == committed_outcomes()


def test_the_key_results(claims):
    by_claim = {c.claim: c.reproduced for c in claims}
    assert by_claim["constant weighting leaves a steady offset in y"]
    assert by_claim["exponential weights (factor 2): no offset"]
    assert by_claim["exponential weights track the circle after about 1 s"]
