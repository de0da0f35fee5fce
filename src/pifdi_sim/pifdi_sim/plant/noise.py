"""Per-trial random streams, drawn in chunks, so a batch is reproducible trial by trial.

Trial ``i`` of a batch with seed ``s_i`` draws exactly the numbers it would draw if run
alone (one numpy Generator per trial and per consumer, seeded from
``SeedSequence(s_i, spawn_key=(stream,))``). Numbers are drawn ``chunk`` rows at a time
so the per-step cost is one slice, not B generator calls.
"""
from __future__ import annotations

import numpy as np

STREAMS = {"sensors": 1, "turbulence": 2, "scenario": 3, "imperfections": 4}   # 4: bias random walks


class TrialNoise:
    """Duck-types ``Generator.standard_normal((B, k))`` with one stream per trial."""

    def __init__(self, seeds, stream: str, chunk: int = 256):
        if stream not in STREAMS:
            raise ValueError(f"unknown noise stream {stream!r}")
        self.seeds = [int(s) for s in np.atleast_1d(seeds)]
        if any(s < 0 for s in self.seeds):
            raise ValueError(f"seeds must be non-negative integers, got {self.seeds}")
        self.gens = [np.random.default_rng(np.random.SeedSequence(s, spawn_key=(STREAMS[stream],)))
                     for s in self.seeds]
        self.chunk = int(chunk)
        self._buf: dict[int, np.ndarray] = {}
        self._pos: dict[int, int] = {}

    @property
    def batch_size(self) -> int:
        return len(self.gens)

    def standard_normal(self, shape) -> np.ndarray:
        B, k = shape
        if B != len(self.gens):
            raise ValueError(f"asked for {B} trials, this stream has {len(self.gens)}")
        pos = self._pos.get(k, self.chunk)
        if pos >= self.chunk:
            # each generator fills its own rows in place (no stacking copy); a new buffer each
            # time, so views handed out earlier keep their numbers
            buf = self._buf[k] = np.empty((len(self.gens), self.chunk, k))
            for g, rows in zip(self.gens, buf):
                g.standard_normal(out=rows)
            pos = 0
        self._pos[k] = pos + 1
        return self._buf[k][:, pos, :]
