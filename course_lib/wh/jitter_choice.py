"""The noisy copies' scale, checked on seeds it was not chosen on (Chapter 04, §3).

Chapter 04 fits its network to ``jitter_copies`` noisy copies of each sample, jittered by
``jitter_scale`` times each sensor's spread at rest. The course picked the scale among candidates
by the range error over the sweep's seeds 0–4, which are also the seeds the chapter reports.
:func:`method_errors` runs the method (the network with the output shift, ρ and WH's caps, from
the starts of ``reproduce wh``) at another seed for each candidate scale, from the same samples,
spread and starts, so that the choice can be tested on held-out seeds::

    python -m course_lib.wh.jitter_choice --seeds 5-9 --update-artifacts

writes ``wh_jitter_heldout.json`` (to ``course_lib/data`` with ``--update-artifacts``).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from course_lib.core import artifacts, paths, seeding, servo, validate
from course_lib.wh.cell import WHCell, WHCellConfig
from course_lib.wh.experiment import goal_pattern
from course_lib.wh.mappings import sensor_spread, train, training_set
from course_lib.wh.protocol import STREAMS, WHConfig, collect_usable, servo_starts
from course_lib.wh.servo_runs import servo_run
from course_lib.wh.summary import summarise

ARTIFACT = "wh_jitter_heldout.json"
COMMAND = "python -m course_lib.wh.jitter_choice --seeds"


def method_errors(
    seed: int, scales: Sequence[float] = (1.0, 3.0), config: WHConfig = WHConfig()
) -> dict[str, dict]:
    """{scale: the method's summary (converged fraction, errors after 50 steps)} at ``seed``.

    Samples, the spread at rest, the jitter draws, the weights and the starts come from the
    seed's streams as in :func:`course_lib.wh.experiment.run_experiment`.
    """
    seed = validate.seed(seed)
    scales = validate.reals(scales, "scales", None, low=0.0)
    streams = seeding.Streams(seed, STREAMS)
    cell = WHCell(WHCellConfig(), seed=streams.int_seed("sample noise"))
    try:
        S_train, M_train, _ = collect_usable(cell, config, config.samples, streams.rng("samples"))
        # the held-out samples too: their reads draw on the cell's noise as in run_experiment
        collect_usable(cell, config, config.test_samples, streams.rng("test samples"))
        cell.place(cell.reference)
        spread = sensor_spread(cell, config.noise_readings)
        cell.place(cell.reference)
        starts, _ = servo_starts(cell, config, streams.rng("starts"))
        out = {}
        for scale in scales:
            cfg = replace(config, jitter_scale=float(scale))
            S_fit, M_fit = training_set(S_train, M_train, cfg, spread, streams.rng("jitter"))
            net, _, _ = train(S_fit, M_fit, cfg, streams.int_seed("weights"))
            cell.rng = streams.rng("servo noise")
            cell.place(cell.reference)
            cell.sense()  # run_experiment's single look at the reference
            s_ref = goal_pattern(cell, cfg.goal_readings)
            shifted = servo.output_shift(net, s_ref)
            runs = [servo_run(cell, shifted, m, s_ref, cell.reference, cfg) for m in starts]
            out[f"{scale:g}"] = summarise(runs, cfg)
        return out
    finally:
        cell.close()


def load(path: Path = paths.DATA / ARTIFACT) -> dict:
    """The committed held-out check: {"scales", "seeds": {seed: {scale: summary}}, ...}."""
    return artifacts.read_json(path, "held-out check of the jitter scale", ("scales", "seeds"))


def _seeds(text: str) -> list[int]:
    if "-" in text:
        low, high = (int(t) for t in text.split("-"))
        return list(range(low, high + 1))
    return [int(t) for t in text.split(",")]


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", required=True, help="held-out seeds, as 5-9 or 5,7")
    parser.add_argument("--scales", default="1,3", help="candidate jitter scales")
    parser.add_argument("--out", default="reports", help="folder of the JSON")
    parser.add_argument("--update-artifacts", action="store_true")
    args = parser.parse_args(argv)
    seeds = _seeds(args.seeds)
    scales = [float(s) for s in args.scales.split(",")]
    result = {
        "provenance": {
            "seeds": seeds,
            "command": f"{COMMAND} {args.seeds}"
            + (" --update-artifacts" if args.update_artifacts else ""),
            "versions": artifacts.versions("numpy", "torch"),
        },
        "scales": scales,
        "seeds": {str(s): method_errors(s, scales) for s in seeds},
    }
    folder = paths.DATA if args.update_artifacts else Path(args.out)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / ARTIFACT).write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
