"""The analysis plan: for every claim of the paper, what is tested and how, fixed before any data.

Each registered claim (:mod:`repro.analyses`) carries a :class:`Plan`: its testable form (the
hypothesis and what would contradict it), the population of maps and why it fits the paper's,
the statistic, the test, the margin of "as good as", the family it is corrected in (Holm), the
checks that come before a verdict, and the decision table (which outcome gives which status).
The numbers a plan names (alphas, margins, the factor a network must beat chance by) are keys of
the profile's ``plan`` section (:data:`PLAN_KEYS`); :mod:`repro.analyses.plan_doc` renders the
plan with the values of a profile, so the document under ``docs/`` and the index's appendix read
the same numbers the rules use.

This module holds data and text only (no numerics, nothing read from a run): a rule takes
nothing from the data it judges.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

__all__ = ["Plan", "PLAN_KEYS", "ASSUMPTION_PLAN", "measured", "plan_values", "plan_keys_of", "fill", "resolve"]

#: The keys of the profile's ``plan`` section, each with what it means (the plan's own words).
PLAN_KEYS = {
    "alpha": "the level of every test, after Holm's correction within its family",
    "equivalence_ratio": "the margin of 'as good as' for sensor counts: two methods are as good as each other when "
                         "the paired location (Hodges-Lehmann) of the per-map ratio of their sensor counts lies "
                         "within [1/r, r]; r = 1.25 is the examples' rule for a count of sensors (within 25%), fixed "
                         "from the paper's own figures (Algorithm 1 needs 24 sensors on its example, Algorithm 2 18 "
                         "and its network 47: the paper calls 18 against 24 'competitive')",
    "chance_factor": "a network is valid for a verdict when the one-sided 95% lower confidence bound of its held-out "
                     "hit rate (its argmax inside Algorithm 1's choice set) exceeds this many times a random pick's",
    "min_untied": "fewest untied maps a paired test needs: below it the test cannot reach alpha whatever the maps "
                  "say (2^(1-n) >= alpha), and the row is inconclusive",
    "stall_margin": "a map can stall (premature saturation) when its street ceiling, every street cell a sensor, is "
                    "below the target plus this many points of coverage",
    "majority": "'most of the time': the share of maps the claim needs, tested one-sided (exact binomial)",
    "under_limit": "the paper's 'less than 100 sensors'",
    "timing_factor": "the paper's speed-up of the network over brute force (1.44 s / 0.08 s = 18x); half of it is "
                     "the criterion's bar",
    "spacing_ratio": "'spaced out': the median nearest-neighbour distance between sensors with non-increasing "
                     "weights over that with constant weights",
}


@dataclass(frozen=True)
class Plan:
    """One claim's entry in the analysis plan (text, with ``{key}`` naming a value of the
    profile's ``plan`` section, filled by :func:`fill`).

    ``hypothesis``: the testable form; ``contrary``: what would contradict it; ``population``:
    the maps (or datasets) and why they fit the paper's; ``statistic``; ``test`` (paired;
    two-sided unless the claim is directional); ``margin``: the margin of "as good as" ('' when
    none); ``family``: the Holm family ('' when the row stands alone); ``mde``: the smallest
    effect the test can see at the study's n, or how it is computed; ``validity``: the checks
    before a verdict (each failing one gives 'inconclusive' with its reason); ``decision``:
    (outcome, status) pairs, every status the rule can reach; ``rule``: the function that
    applies it (module:function), tested for each of its statuses."""

    hypothesis: str
    contrary: str
    population: str
    statistic: str
    test: str
    decision: tuple
    rule: str
    margin: str = ""
    family: str = ""
    mde: str = ""
    validity: tuple = field(default_factory=tuple)

    def statuses(self) -> tuple[str, ...]:
        """The statuses of the decision table, in its order, each once."""
        out = []
        for _, s in self.decision:
            if s not in out:
                out.append(s)
        return tuple(out)

    def keys(self) -> set[str]:
        """The ``plan`` keys its text names."""
        text = " ".join([self.hypothesis, self.contrary, self.population, self.statistic, self.test, self.margin,
                         self.family, self.mde, *self.validity, *(o for o, _ in self.decision)])
        return set(re.findall(r"\{(\w+)\}", text))


def plan_values(config: dict) -> dict:
    """The ``plan`` section of a profile (a dict of :data:`PLAN_KEYS`), checked: every key there,
    no other; a ValueError naming what is missing or unknown."""
    p = config.get("plan", config) if isinstance(config, dict) else None
    if not isinstance(p, dict):
        raise ValueError("the profile needs a 'plan' section (params/default.yaml)")
    missing, unknown = sorted(set(PLAN_KEYS) - set(p)), sorted(set(p) - set(PLAN_KEYS))
    if missing or unknown:
        raise ValueError(f"plan: missing keys {missing}, unknown keys {unknown}; the keys are {sorted(PLAN_KEYS)}")
    return dict(p)


def plan_keys_of(plan: Plan) -> set[str]:
    """The ``plan`` keys ``plan`` names (an unknown one is a ValueError: a typo in the plan)."""
    keys = plan.keys()
    bad = keys - set(PLAN_KEYS)
    if bad:
        raise ValueError(f"the plan names unknown keys {sorted(bad)}; known: {sorted(PLAN_KEYS)}")
    return keys


def fill(text: str, values: dict) -> str:
    """``text`` with each ``{key}`` replaced by the profile's value (``{alpha}`` -> 0.05)."""
    return re.sub(r"\{(\w+)\}", lambda m: f"{values[m.group(1)]:g}" if isinstance(values[m.group(1)], float)
                  else str(values[m.group(1)]), text)


def resolve(rule: str):
    """The function a plan's ``rule`` names (``"repro.analyses.study_claims:status_no_gap"``)."""
    import importlib

    module, _, name = rule.partition(":")
    if not module.startswith("repro.") or not name:
        raise ValueError(f"a plan's rule is 'repro.module:function', got {rule!r}")
    return getattr(importlib.import_module(module), name)


def measured() -> str:
    """The rule of an assumption row: a convention the paper leaves open is measured, never judged."""
    return "assumption"


#: The plan of every assumption row that states none of its own: measured and reported, not judged.
ASSUMPTION_PLAN = Plan(
    hypothesis="none: a convention the paper leaves open (fixed by the project's design notes, or inferred), not a "
               "claim of the paper",
    contrary="nothing: an assumption is not judged", population="the report's own maps (its maps line)",
    statistic="the measured quantity the row names", test="none", decision=(("measured and reported", "assumption"),),
    rule="repro.analyses.plan:measured")
