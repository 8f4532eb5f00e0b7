"""``python -m course_lib bench`` figures of the WH cell: one servo step and its parts (ms)."""

from __future__ import annotations

import numpy as np

from course_lib.core import nets, servo
from course_lib.core.threads import set_count as set_torch_threads
from course_lib.vision import blobs
from course_lib.wh.cell import WHCell
from course_lib.wh.mappings import NetworkMapping, Normaliser
from course_lib.wh.protocol import WHConfig, sample_motions
from course_lib.wh.servo_runs import wh_step


def bench() -> dict[str, float]:
    """``python -m course_lib bench``: one servo step of the WH cell and its parts (ms)."""
    from course_lib.core.timing import timeit

    set_torch_threads(1)
    config = WHConfig()
    cell = WHCell()
    rng = np.random.default_rng(0)
    norm = Normaliser(np.zeros(12), np.ones(12), config.motion_range)
    net = NetworkMapping.from_model(nets.mlp([12, config.hidden, 6], seed=0), norm)
    s_ref = cell.sense()
    mapping, step = servo.output_shift(net, s_ref), wh_step(config)
    small = sample_motions(config, 1, rng)[0] * 0.05

    def servo_step() -> None:  # sense (2 renders, blobs, ranges, noise), recall, cap, move
        cell.move(step(mapping(cell.sense())))

    def physics() -> None:  # one control period of the joint servos
        cell.settle()

    images = cell.images()
    figures = {
        "wh_servo_step_ms": timeit(servo_step, 50, warmup=3),
        "wh_physics_only_step_ms": timeit(physics, 50),
        "wh_render_pair_ms": timeit(cell.images, 50),
        "wh_blob_detect_pair_ms": timeit(
            lambda: [blobs.detect(im, cell.blob_config) for im in images], 50
        ),
        "wh_ik_ms": timeit(lambda: cell.command(small), 50),
        "wh_network_ms": timeit(lambda: mapping(s_ref), 200),
    }
    cell.close()
    return figures
