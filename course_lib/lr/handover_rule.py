"""Which hand-over rule the data choose: "settle first" against LR's immediate hand-over.

LR §IV-A hand over to the SRC as soon as the object is in the activation area ("take over at
once"). "Settle first" (``CombinedConfig.settle_first``) lets the LRC's move arrive first. The
two are compared on every draw the committed artifacts hold:

- **paired attempts** (the same start, bowl and noise under both rules): the committed
  lr-combined run (nominal cell) and lr-probes (nominal, LRC bias, table-camera noise). For each:
  the attempts grasped under one rule only, the exact McNemar (sign) test on them, the
  difference in success rate with an exact interval conditional on the discordant pairs, and
  the paired difference in time per grasp;
- **rates only** over the sweep's seeds (``course_lib/data/sweep_summary.json``): the attempts
  were paired there too, but the summary keeps rates, not outcomes, so only the per-seed
  differences and a sign test over seeds can be computed.

:func:`verdict` turns the paired tests into the rule: the one that grasps significantly more
somewhere and significantly less nowhere; if neither, LR's.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from course_lib.core import validate

SETTLE = "settle first"
AT_ONCE = "take over at once"  # LR §IV-A's rule
RULES = (SETTLE, AT_ONCE)
LEVEL = 0.05  # two-sided significance level of the paired tests


def rule_name(settle_first: bool) -> str:
    """The rule's name for ``CombinedConfig.settle_first``."""
    return SETTLE if settle_first else AT_ONCE


def _outcomes(x: Any, name: str) -> list[tuple[str, float]]:
    if not isinstance(x, list | tuple) or not all(
        isinstance(o, list | tuple) and len(o) == 2 and isinstance(o[0], str) for o in x
    ):
        raise ValueError(f"{name} must be a list of (reason, time) pairs, got {x!r:.80}")
    return [(str(r), float(t)) for r, t in x]


def paired_time(a: list, b: list) -> dict[str, Any]:
    """Time per grasp, ``a`` minus ``b``, over the attempts both grasped; t-interval of the mean."""
    from scipy import stats

    a, b = _outcomes(a, "a"), _outcomes(b, "b")
    diff = np.array([x[1] - y[1] for x, y in zip(a, b, strict=True) if x[0] == y[0] == "grasped"])
    out: dict[str, Any] = {"pairs": len(diff), "mean_s": float(diff.mean()) if len(diff) else None}
    if len(diff) >= 2 and np.ptp(diff) > 0:
        ci = stats.ttest_1samp(diff, 0.0).confidence_interval(0.95)
        out["ci95_s"] = [float(ci.low), float(ci.high)]
    else:
        out["ci95_s"] = None
    return out


def discordant(a: list, b: list) -> tuple[int, int, float | None]:
    """Paired attempts (lists of (reason, time), same order): how many only ``a`` grasped, how
    many only ``b``, and the exact two-sided McNemar (sign) test on them (None: none differ)."""
    from scipy.stats import binomtest

    a, b = _outcomes(a, "a"), _outcomes(b, "b")
    if len(a) != len(b) or not a:
        raise ValueError(f"need the same, non-zero number of attempts, got {len(a)} and {len(b)}")
    only_a = sum(x[0] == "grasped" != y[0] for x, y in zip(a, b, strict=True))
    only_b = sum(y[0] == "grasped" != x[0] for x, y in zip(a, b, strict=True))
    d = only_a + only_b
    return only_a, only_b, float(binomtest(only_b, d).pvalue) if d else None


def paired(settle: list, at_once: list) -> dict[str, Any]:
    """Compare the two rules on the same attempts (lists of (reason, time), same order).

    ``difference`` is the success rate of taking over at once minus that of settling first;
    its 95 % interval is exact conditional on the number of discordant pairs d (Clopper–Pearson
    on the share q of them that only taking over at once grasped: (d/n)(2q − 1)). ``p`` is the
    exact two-sided McNemar (sign) test of "the rules grasp equally often" (None: no pair
    differs). ``time_settle_minus_at_once`` is :func:`paired_time`."""
    from scipy.stats import binomtest

    a, b = _outcomes(settle, "settle"), _outcomes(at_once, "at_once")
    if len(a) != len(b) or not a:
        raise ValueError(f"need the same, non-zero number of attempts, got {len(a)} and {len(b)}")
    n = len(a)
    only_settle, only_at_once, p = discordant(a, b)
    d = only_settle + only_at_once
    out: dict[str, Any] = {
        "attempts": n,
        "grasped": {
            SETTLE: sum(x[0] == "grasped" for x in a),
            AT_ONCE: sum(y[0] == "grasped" for y in b),
        },
        "only_settle_first": only_settle,
        "only_at_once": only_at_once,
        "difference": (only_at_once - only_settle) / n,
        "p": None,
        "difference_ci95": [0.0, 0.0],
    }
    if d:
        ci = binomtest(only_at_once, d).proportion_ci(0.95, method="exact")
        out["p"] = p
        out["difference_ci95"] = [d / n * (2 * ci.low - 1), d / n * (2 * ci.high - 1)]
    out["time_settle_minus_at_once"] = paired_time(a, b)
    return out


def by_rule(comb: dict) -> dict[str, dict[str, Any]]:
    """The nominal attempts of an lr-combined run's ``combined`` section by hand-over rule: its
    default (``combined``) and its ablation, each labelled with its ``rule``."""
    runs = [comb["combined"], comb["ablation"]]
    rules = {r.get("rule") for r in runs}
    if rules != set(RULES):
        raise ValueError(
            f"combined results must hold both rules {RULES}, got {sorted(map(str, rules))}"
        )
    return {r["rule"]: r for r in runs}


def paired_draws(probe: dict, combined_results: dict) -> dict[str, dict[str, Any]]:
    """:func:`paired` on every paired set of the committed artifacts: the lr-combined run's
    nominal attempts (:func:`by_rule`) and each lr-probes condition pooled over its
    replicates."""
    runs = by_rule(combined_results["combined"])
    seed = combined_results.get("seed")
    out = {
        f"lr-combined, nominal (seed {seed})": paired(
            runs[SETTLE]["outcomes"], runs[AT_ONCE]["outcomes"]
        )
    }
    reps = probe["handover"]["replicates"]
    for condition in probe["handover"]["pooled"]:
        a = [o for rep in reps for o in rep[condition][SETTLE]["outcomes"]]
        b = [o for rep in reps for o in rep[condition][AT_ONCE]["outcomes"]]
        out[f"lr-probes, {condition} (seed {probe.get('seed')})"] = paired(a, b)
    return out


def settle_first_rates(figures: dict) -> dict[str, float | None]:
    """Per seed, the combined success of settling first in a sweep summary's lr-combined
    figures: ``combined_success_rate_settle_first``, or — in a summary from before that figure
    existed, when settling first was the default — ``combined_success_rate``."""
    key = "combined_success_rate_settle_first"
    return figures[key if key in figures else "combined_success_rate"]["values"]


def over_seeds(summary: dict) -> dict[str, dict[str, Any]]:
    """Rates only, seed by seed, from a sweep summary: at-once minus settle-first success in the
    nominal cell (lr-combined) and under LRC bias (lr-probes), and the table-noise time
    difference; per comparison the seeds where each rule is ahead and the exact sign test over
    the seeds that differ."""
    from scipy.stats import binomtest

    comb, probes = summary["lr-combined"]["figures"], summary["lr-probes"]["figures"]
    pairs = {
        "nominal (lr-combined), success": (
            settle_first_rates(comb),
            comb["combined_success_rate_immediate_handover"]["values"],
        ),
        "LRC bias (lr-probes), success": (
            probes[f"handover/lrc bias/{SETTLE}"]["values"],
            probes[f"handover/lrc bias/{AT_ONCE}"]["values"],
        ),
    }
    out: dict[str, dict[str, Any]] = {}
    for name, (a, b) in pairs.items():
        seeds = sorted(set(a) & set(b), key=int)
        seeds = [s for s in seeds if a[s] is not None and b[s] is not None]
        diff = {s: round(float(b[s]) - float(a[s]), 4) for s in seeds}
        ahead = sum(v > 0 for v in diff.values())
        behind = sum(v < 0 for v in diff.values())
        out[name] = {
            "difference_by_seed": diff,
            "seeds_at_once_ahead": ahead,
            "seeds_settle_ahead": behind,
            "seeds_tied": len(diff) - ahead - behind,
            "p_sign_over_seeds": float(binomtest(ahead, ahead + behind).pvalue)
            if ahead + behind
            else None,
        }
    noise = probes["handover/table noise/time_settle_minus_at_once_s"]["values"]
    out["table noise (lr-probes), time settle − at once (s)"] = {
        "difference_by_seed": {s: v for s, v in sorted(noise.items(), key=lambda kv: int(kv[0]))},
    }
    return out


def verdict(draws: dict[str, dict[str, Any]], level: float = LEVEL) -> tuple[str, str]:
    """(rule, why) from :func:`paired_draws`: the rule that grasps significantly more (p <
    ``level``) in some paired set and significantly less in none; otherwise LR's, take over at
    once."""
    validate.real(level, "level", low=0.0, high=1.0, open_low=True, open_high=True)
    better: dict[str, list[str]] = {SETTLE: [], AT_ONCE: []}
    for name, d in draws.items():
        if d["p"] is not None and d["p"] < level:
            better[AT_ONCE if d["difference"] > 0 else SETTLE].append(name)
    if better[AT_ONCE] and not better[SETTLE]:
        return AT_ONCE, f"grasps significantly more in: {', '.join(better[AT_ONCE])}"
    if better[SETTLE] and not better[AT_ONCE]:
        return SETTLE, f"grasps significantly more in: {', '.join(better[SETTLE])}"
    return AT_ONCE, "neither rule is significantly better everywhere: LR's rule (§IV-A)"


def sweep_default_rule(summary: dict) -> str:
    """The rule a sweep summary's lr-combined figures were measured with (those not named for a
    rule): settling first in a summary from before ``combined_success_rate_settle_first``
    existed (the default then), else ``CombinedConfig``'s default."""
    from course_lib.lr.combined import CombinedConfig

    if "combined_success_rate_settle_first" not in summary["lr-combined"]["figures"]:
        return SETTLE
    return rule_name(CombinedConfig().settle_first)
