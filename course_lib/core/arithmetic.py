"""The arithmetic a run's torch sums use, as a factor of a sweep's draws.

A learned figure of LR's depends on torch's last bits (Chapter 06: grasp physics at σ's border
is a knife edge), and those differ between processors. A claim over seeds on one processor is
therefore judged again under another arithmetic on the same machine: ATen's portable kernels
(``ATEN_CPU_CAPABILITY=default``, no AVX2/AVX-512 paths) with MKL's reproducible mode
(``MKL_CBWR=COMPATIBLE``), each of which moves torch's bits on Intel and AMD alike. Both are
read when torch loads, so they are set in the environment of a fresh process: a sweep's Ray
task of that draw.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping

DEFAULT = "default"
SETTINGS: Mapping[str, Mapping[str, str]] = {
    DEFAULT: {},  # the machine's own: ATen's widest vector kernels, MKL's fastest path
    "generic": {"ATEN_CPU_CAPABILITY": "default", "MKL_CBWR": "COMPATIBLE"},
}
_DRAW = re.compile(r"(\d+)(?:@([a-z][a-z0-9_-]*))?")


def env(name: str) -> dict[str, str]:
    """The environment variables of arithmetic ``name``; ValueError naming the known ones."""
    if name not in SETTINGS:
        raise ValueError(f"arithmetic must be one of {sorted(SETTINGS)}, got {name!r}")
    return dict(SETTINGS[name])


def draw_key(seed: int, name: str = DEFAULT) -> str:
    """A draw's key in a sweep summary: ``"3"`` at the default arithmetic, ``"3@generic"``."""
    env(name)
    return str(seed) if name == DEFAULT else f"{seed}@{name}"


def parse_draw(key: str | int) -> tuple[int, str]:
    """``"3@generic"`` → (3, "generic"); ``"3"`` or 3 → (3, "default")."""
    m = _DRAW.fullmatch(str(key))
    if not m:
        raise ValueError(f"a draw is SEED or SEED@ARITHMETIC, got {key!r}")
    name = m[2] or DEFAULT
    env(name)
    return int(m[1]), name


def active() -> dict[str, str]:
    """What this process computes with: ATen's CPU capability and the settings' variables."""
    import torch

    names = sorted({k for s in SETTINGS.values() for k in s})
    return {
        "aten_cpu_capability": str(torch.backends.cpu.get_cpu_capability()),
        **{k: os.environ.get(k, "") for k in names},
    }
