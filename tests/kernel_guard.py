"""``make test-kernels``' guard: proves that its environment changes torch's arithmetic here.

``python tests/kernel_guard.py NAME=VALUE ...`` hashes a small torch fit's gradient and a matrix
product (the probe of ``kernel_matrix``) in a fresh process under the default environment (the
named variables removed) and under the given settings, prints both hashes, and exits 1 when they
agree: then the second run of the unit tests would repeat the first one's arithmetic on this
processor (as ``MKL_ENABLE_INSTRUCTIONS=SSE4_2`` does on AMD processors).
"""

from __future__ import annotations

import os
import subprocess
import sys

PROBE = """
import hashlib, torch
torch.manual_seed(0); torch.set_num_threads(1)
x = torch.randn(4000, 9); a = torch.randn(300, 37) @ torch.randn(37, 53)
net = torch.nn.Sequential(torch.nn.Linear(9, 20), torch.nn.Sigmoid(), torch.nn.Linear(20, 20),
                          torch.nn.Sigmoid(), torch.nn.Linear(20, 1))
(net(x) ** 2).sum().backward()
print(hashlib.sha1(net[0].weight.grad.numpy().tobytes() + a.numpy().tobytes()).hexdigest()[:12])
"""


def parse(settings: list[str]) -> dict[str, str]:
    """``["A=1", "B=x"]`` → {"A": "1", "B": "x"}; ValueError for an item without ``=``."""
    out = {}
    for item in settings:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise ValueError(f"a setting is NAME=VALUE, got {item!r}")
        out[name] = value
    return out


def probe(env: dict[str, str]) -> str:
    """The probe's hash in a fresh Python with environment ``env``."""
    done = subprocess.run(
        [sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, check=False
    )
    if done.returncode != 0:
        raise RuntimeError(f"the probe failed: {done.stderr.strip()[-500:]}")
    return done.stdout.strip().splitlines()[-1]


def compare(settings: dict[str, str], base: str | None = None) -> tuple[str, str]:
    """The probe's hash under the default environment (``base`` if given) and under
    ``settings``; the default is this environment without the variables ``settings`` names."""
    default = {k: v for k, v in os.environ.items() if k not in settings}
    return base or probe(default), probe({**default, **settings})


def main(argv: list[str]) -> int:
    try:
        settings = parse(argv)
    except ValueError as exc:
        print(f"kernel_guard: {exc}", file=sys.stderr)
        return 2
    if not settings:
        print("kernel_guard: give the settings to check, e.g. MKL_CBWR=COMPATIBLE", file=sys.stderr)
        return 2
    base, moved = compare(settings)
    shown = " ".join(argv)
    if base == moved:
        print(
            f"test-kernels: {shown} leaves torch's bits as they are on this processor (probe"
            f" {base} either way): the unit tests would rerun the same arithmetic",
            file=sys.stderr,
        )
        return 1
    print(f"test-kernels: torch's arithmetic under {shown}: probe {base} (default) -> {moved}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
