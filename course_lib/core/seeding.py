"""Named, independent random streams from one run seed (``numpy.random.SeedSequence``).

A reproduce section declares its streams once, as a table of names and stream numbers, and draws
every random quantity from one of them: ``Streams(seed, STREAMS).rng("starts")`` for numpy,
``.int_seed("weights")`` for an API that takes an integer seed (``nets.mlp``, a cell's sensor
noise, an environment's reset). Stream ``k`` of run seed ``s`` is ``SeedSequence([s, k])``, so

- ``--seed`` changes every draw of the section (no stream keeps a fixed seed);
- drawing more from one stream (more samples, more starts) leaves every other stream's draws;
- two run seeds never share a stream, so a sweep over seeds is a set of independent runs.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np


def _check_seed(seed: object) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be an integer ≥ 0, got {seed!r}")
    return int(seed)


@dataclass(frozen=True)
class Streams:
    """The random streams of one run: ``names`` maps each stream's name to its number."""

    seed: int
    names: Mapping[str, int] = field(repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "seed", _check_seed(self.seed))
        ids = dict(self.names)
        for name, k in ids.items():
            if not isinstance(name, str) or not name:
                raise ValueError(f"names: a stream name must be a non-empty string, got {name!r}")
            if isinstance(k, bool) or not isinstance(k, int) or k < 0:
                raise ValueError(f"names: stream {name!r} needs an integer number ≥ 0, got {k!r}")
        if len(set(ids.values())) != len(ids):
            raise ValueError(f"names: two streams share a number: {ids}")
        object.__setattr__(self, "names", MappingProxyType(ids))

    def sequence(self, name: str, *key: int) -> np.random.SeedSequence:
        """The stream's ``SeedSequence``; ``key`` picks an independent sub-stream (e.g. per
        attempt), so one attempt's draws do not depend on how many the others made."""
        if name not in self.names:
            raise ValueError(f"name: no stream {name!r}; this run has {', '.join(self.names)}")
        for k in key:
            _check_seed(k)
        return np.random.SeedSequence([self.seed, self.names[name], *map(int, key)])

    def rng(self, name: str, *key: int) -> np.random.Generator:
        """A numpy generator on the stream."""
        return np.random.default_rng(self.sequence(name, *key))

    def int_seed(self, name: str, *key: int) -> int:
        """A 31-bit integer from the stream, for APIs that take an integer seed (torch weights,
        ``np.random.default_rng(int)``, ``gymnasium`` resets, a cell's sensor noise)."""
        return int(self.sequence(name, *key).generate_state(1, np.uint32)[0] >> 1)
