"""Claim rows: the statuses a claim can have, one row of the claims table joined with its
registered spec (:mod:`repro.analyses`), and the one rule for numbers read off a figure.

The analyses (``repro.analyses.<name>``) decide their claims' statuses here; :mod:`repro.analyses.reporting`
(the interface that writes and renders them) re-exports these names.
"""

from __future__ import annotations

from repro.analyses import analysis_of, claim_spec

__all__ = ["STATUSES", "STATUS_MEANING", "HALF_SCALE", "scale_verdict", "claim", "status_within", "EXAMPLE_RULE", "example_status", "fmt", "seed_ranges"]

STATUSES = ("reproduced", "reproduced at reduced scale", "differs", "not reproduced", "contrary at reduced scale",
            "inconclusive", "not yet", "assumption")

#: Below this share of the paper's scale (data, parameters, samples) a contrary measurement is
#: "contrary at reduced scale", not "not reproduced".
HALF_SCALE = 0.5

#: What each status means (the index's legend).
STATUS_MEANING = {
    "reproduced": "measured at a scale that can decide (at least half the paper's), and within the claim's criterion",
    "reproduced at reduced scale": "measured, and within the claim's criterion, at below half the paper's scale "
                                   "(data, network): the note gives the ratio; the paper's scale may still differ",
    "differs": "measured, and outside the criterion on a number (the claim's direction may still hold)",
    "not reproduced": "measured at a scale that can decide (at least half the paper's), and contrary to the claim",
    "contrary at reduced scale": "measured, and contrary to the claim (a decided test or disjoint intervals the "
                                 "other way), at below half the paper's scale (data, network): the note gives the "
                                 "ratio; the paper's scale may still reproduce it",
    "inconclusive": "measured, but the measurement cannot decide, or a check before the verdict failed: too few "
                    "untied maps for the test to reach alpha, a network no better than a random pick, a population "
                    "where the claimed effect cannot occur, an existence claim not observed, overlapping intervals, "
                    "or repeated measurements that disagree (the row says which)",
    "not yet": "the analysis has not run in this profile",
    "assumption": "a convention the paper leaves open: measured, not judged",
}

def claim(id: str, claim: str, paper: str, reproduced: str, status: str, report: str, note: str = "",
          varies: bool = False, maps: str | None = None) -> dict:
    """One row of the claims table, joined with the claim's registered class, place in the paper
    and criterion (:mod:`repro.analyses`; an unregistered id is a ValueError). ``maps``: where
    the row's maps came from (default: its analysis's). ``varies``: the row's values are
    measurements that change from run to run (timings); :func:`write_claims` keeps such rows in
    a file of their own."""
    if status not in STATUSES:
        raise ValueError(f"status must be one of {STATUSES}, got {status!r}")
    try:
        spec, an = claim_spec(id), analysis_of(id)
    except KeyError as err:
        raise ValueError(str(err).strip('"')) from None
    row = {"id": id, "claim": claim, "paper": paper, "reproduced": reproduced, "status": status,
           "report": report, "note": note, "class": spec.cls, "where": spec.where, "criterion": spec.criterion,
           "maps": maps or an.maps}
    if varies:
        row["varies"] = True
    return row


def scale_verdict(favourable: bool, contrary: bool, ratio: float) -> str:
    """The verdict of a claim measured at ``ratio`` of the paper's scale (ours / the paper's).
    Scale qualifies both directions: when the measurement is ``favourable``, 'reproduced' at half
    the paper's scale or more, else 'reproduced at reduced scale'; when it is ``contrary``
    (decided the other way), 'not reproduced', else 'contrary at reduced scale'; when it is
    neither (undecided), 'not reproduced' at half the scale or more (the claimed effect, at the
    paper's size, did not show), else 'inconclusive'."""
    if favourable and contrary:
        raise ValueError("a measurement cannot be both favourable and contrary")
    small = ratio < HALF_SCALE
    if favourable:
        return "reproduced at reduced scale" if small else "reproduced"
    if contrary:
        return "contrary at reduced scale" if small else "not reproduced"
    return "inconclusive" if small else "not reproduced"


def status_within(reproduced: float, paper: float, rel: float | None = None, abs_: float | None = None) -> str:
    """'reproduced' when ``reproduced`` is within ``rel`` (relative) or ``abs_`` of ``paper``, else 'differs'."""
    ok = False
    if rel is not None:
        ok |= abs(reproduced - paper) <= rel * abs(paper)
    if abs_ is not None:
        ok |= abs(reproduced - paper) <= abs_
    return "reproduced" if ok else "differs"


#: The one rule for numbers read off one example map (a figure's caption).
EXAMPLE_RULE = "within 10 percentage points for a coverage, within 25% for a count of sensors"


def example_status(reproduced: float | None, paper: float, kind: str) -> str:
    """:data:`EXAMPLE_RULE`: ``kind`` 'coverage' (both in %, 10 points) or 'count' (sensors, 25%);
    ``reproduced`` None (never reached) is 'not reproduced'."""
    if kind not in ("coverage", "count"):
        raise ValueError(f"kind must be 'coverage' or 'count', got {kind!r}")
    if reproduced is None:
        return "not reproduced"
    return status_within(reproduced, paper, abs_=10.0) if kind == "coverage" else status_within(reproduced, paper, rel=0.25)


def fmt(x: float, digits: int = 0) -> str:
    """``x`` rounded half away from zero to ``digits`` decimals, for claim rows (Python's format
    rounds a median of 12.5 to "12", half to even; a reader expects "13")."""
    from decimal import ROUND_HALF_UP, Decimal

    q = Decimal(1).scaleb(-digits)
    return str(Decimal(repr(float(x))).quantize(q, rounding=ROUND_HALF_UP))


def seed_ranges(seeds) -> str:
    """Seeds as runs of consecutive values, for the maps line of a report or a claim row:
    [1000, 1001, 1002, 1005] -> '1000-1002, 1005'; none -> 'none'."""
    s = sorted({int(v) for v in seeds})
    out, i = [], 0
    while i < len(s):
        j = i
        while j + 1 < len(s) and s[j + 1] == s[j] + 1:
            j += 1
        out.append(f"{s[i]}" if i == j else f"{s[i]}-{s[j]}")
        i = j + 1
    return ", ".join(out) or "none"
