"""NFQ's saved policies: a Q-function or a mean of several as ``.npz`` (weights, action
encodings, state scaling, metadata; plain arrays, no pickle), read back with the file named
when it is not one.
"""

from __future__ import annotations

from pathlib import Path

from course_lib.core import artifacts
from course_lib.core.q_mlp import MeanQ, QFunction


def save_policy(path: str | Path, q: QFunction | MeanQ, metadata: dict | None = None) -> Path:
    """Write a Q-function (weights, action encodings, state scaling, metadata) as ``.npz``;
    a :class:`MeanQ` stores each member's weights (``w0_…``, ``w1_…``, …)."""
    members = q.members if isinstance(q, MeanQ) else [q]
    first = members[0]
    if any((m.hidden, m.output) != (first.hidden, first.output) for m in members):
        raise ValueError("a saved MeanQ's members must share hidden sizes and output")
    meta = {"hidden": list(first.hidden), "output": first.output, **(metadata or {})}
    if isinstance(q, MeanQ):
        meta["members"] = len(members)
        weights = {f"w{i}_{k}": v for i, m in enumerate(members) for k, v in m.weights().items()}
    else:
        weights = {f"w_{k}": v for k, v in q.weights().items()}
    arrays = {"actions": first.actions, "low": first.low, "high": first.high, **weights}
    return artifacts.save_npz(path, arrays, meta)


def load_policy(path: str | Path) -> QFunction | MeanQ:
    """Load a Q-function written by :func:`save_policy` (plain arrays, no pickle); an
    ArtifactError names the file when it is not one (a predictor, NaN weights, a bad zip).

    The result's ``greedy`` is the policy; ``.metadata`` holds what was saved.
    """
    with artifacts.open_npz(path, "Q-function policy", ["metadata", "actions", "low", "high"]) as f:
        meta = artifacts.metadata(f, ["hidden", "output"])
        prefixes = [f"w{i}_" for i in range(meta["members"])] if "members" in meta else ["w_"]
        members = []
        for prefix in prefixes:
            q = QFunction(f["actions"], f["low"], f["high"], meta["hidden"], output=meta["output"])
            weights = {
                k[len(prefix) :]: artifacts.array(f, k) for k in f.files if k.startswith(prefix)
            }
            q.load_weights(weights)
            members.append(q)
    policy: QFunction | MeanQ = MeanQ(members) if "members" in meta else members[0]
    policy.metadata = meta
    return policy
