"""The analysis plan rendered: every registered claim's :class:`repro.analyses.plan.Plan` with
the values of a profile's ``plan`` section, as rows (the index's appendix) and as Markdown
(``docs/analysis-plan.md``, written by ``repro report plan``)."""

from __future__ import annotations

from repro.analyses import ANALYSES
from repro.analyses.claims import STATUS_MEANING
from repro.analyses.plan import PLAN_KEYS, fill, plan_keys_of, plan_values

__all__ = ["plan_rows", "plan_markdown"]


def plan_rows(values: dict) -> list[dict]:
    """Every registered claim's plan with the profile's values: one dict per claim with ``id``,
    ``where``, ``class`` and each :class:`Plan` field as text (decision as 'outcome -> status'
    lines), in the registry's order."""
    values = plan_values(values)
    rows = []
    for a in ANALYSES:
        for c in a.claims:
            if c.plan is None:
                continue
            p = c.plan
            plan_keys_of(p)
            rows.append({"id": c.id, "where": c.where, "class": c.cls, "analysis": a.name,
                         "hypothesis": fill(p.hypothesis, values), "contrary": fill(p.contrary, values),
                         "population": fill(p.population, values), "statistic": fill(p.statistic, values),
                         "test": fill(p.test, values), "margin": fill(p.margin, values) or "none",
                         "family": fill(p.family, values) or "none (stands alone)",
                         "mde": fill(p.mde, values) or "not applicable",
                         "validity": [fill(v, values) for v in p.validity],
                         "decision": [(fill(o, values), s) for o, s in p.decision], "rule": p.rule})
    return rows


def plan_markdown(values: dict, profile: str = "default") -> str:
    """The analysis plan as a Markdown document (``docs/analysis-plan.md`` is this for the
    default profile; a test keeps the two the same)."""
    v = plan_values(values)
    out = ["# Analysis plan", "",
           "Written before the data: for every claim of the paper the project checks, what is tested, on which maps, "
           "by which statistic and test, with which margin, corrected in which family, and which outcome gives which "
           "status. The rules in `src/repro/analyses` apply exactly this; the claims table (`reports/index.html`) "
           "names each row's entry here by its id, and its appendix repeats this table.", "",
           f"This page is generated from the registry (`repro.analyses`, each claim's `Plan`) with the values of the "
           f"`{profile}` profile's `plan` section (`repro report plan --out docs/analysis-plan.md` writes "
           "it; a test keeps it in step).", "", "## Values", "", "| key | value | meaning |", "|---|---|---|"]
    out += [f"| `{k}` | {v[k]} | {m} |" for k, m in PLAN_KEYS.items()]
    out += ["", "## Conventions of every paired test", "",
            "- The unit is a map: each method runs once (placement seed 0) on the same maps; the count is the sensors "
            "a run needs to reach the threshold, and a run that never reaches it within `max_sensors` counts as "
            "`max_sensors + 1` (censored; the count it needs is at least that).",
            "- Maps without any building are left out of every paired test of sensor counts: every method needs "
            "exactly k sensors there, so they are ties by construction and carry no information about the "
            "methods. They are counted and reported.",
            "- Ties (a difference of zero after any shift by a margin) are dropped (Wilcoxon's own zero method); "
            f"a test with fewer than `min_untied` = {v['min_untied']} untied maps, or with too few for its smallest "
            "exact p-value to survive Holm over its family (2^-n x the family's size < alpha), cannot reach alpha "
            "and gives 'inconclusive'.",
            "- A directional claim is 'not reproduced' when the test the other way rejects, or when the two are shown "
            "equivalent within the margin (TOST: no difference to find); a difference neither shown nor ruled out "
            "is 'inconclusive': low power is not evidence against a claim.",
            "- Equivalence (\"no gap\", \"as competitive\"): two one-sided Wilcoxon signed-rank tests (TOST) on the "
            f"per-map log ratio of the counts against +-log({v['equivalence_ratio']}); equivalent when both reject "
            "(p = the larger). Beyond the margin: a one-sided test that the log ratio exceeds the margin on one side "
            "(p = the smaller side, Bonferroni x2). Shifted differences are rounded to 12 decimals before ties are "
            "dropped, so a count ratio of exactly the margin (25 / 20) is a tie whatever the rounding of the logs.",
            "- A claim with several component tests (every pair, every method) is an intersection-union test: its "
            "p-value is the largest of its components'. Claims of one family are then corrected together by Holm's "
            f"step-down method at alpha = {v['alpha']}.",
            "- Scale: a row measured below half the paper's scale (its 50 maps; data, network) is 'reproduced at "
            "reduced scale' or 'contrary at reduced scale'; at half or more, 'reproduced' or 'not reproduced'.",
            "- Validity comes before a verdict: a failed check gives 'inconclusive' with its reason in the row.", "",
            "## Revisions, and what had been seen", "",
            "- The rules were revised once, after a review of the code and before any verdict of the default "
            "profile had been computed (only the CI profile's toy results and unit-test inputs had been seen): "
            "a directional claim not shown either way became 'inconclusive' instead of 'not reproduced'; the fewest "
            "untied maps a test needs was sized for Holm over its family; every study row took its scale (maps / "
            "the paper's 50); ties at the margin were made exact; the smallest detectable effect became one-sided "
            "at alpha / the family; the consistency intervals took their level from alpha and became inconclusive "
            "under censoring; a stall was counted only on a map that can stall.",
            "- The spaced-out claim's size (8 maps x 15 sensors) was cut from 10 x 20 for its cost in the default "
            "run after both sizes had been measured once; both gave the same verdict.",
            "- The real squares are selected to match the paper's building statistics (`study.real.select: paper`) "
            "from the statistics of the candidate squares alone, before any placement ran on them; the matching "
            "rule (medians inside the paper's quartiles, the share under 2% inside its range) was fixed first.",
            "",
            "## Statuses", ""]
    out += [f"- **{s}**: {m}" for s, m in STATUS_MEANING.items()]
    out += ["", "## Claims", ""]
    for r in plan_rows(v):
        out += [f"### `{r['id']}`", "", f"*{r['where']}* · class: {r['class']} · report: {r['analysis']} · "
                f"rule: `{r['rule']}`", "",
                f"- **Hypothesis**: {r['hypothesis']}", f"- **Contrary**: {r['contrary']}",
                f"- **Population**: {r['population']}", f"- **Statistic**: {r['statistic']}",
                f"- **Test**: {r['test']}", f"- **Margin**: {r['margin']}", f"- **Family**: {r['family']}",
                f"- **Smallest effect it can see**: {r['mde']}"]
        if r["validity"]:
            out += ["- **Before the verdict**:"] + [f"  - {c}" for c in r["validity"]]
        out += ["- **Decision**:"] + [f"  - {o} -> **{s}**" for o, s in r["decision"]]
        out.append("")
    return "\n".join(out).rstrip() + "\n"
