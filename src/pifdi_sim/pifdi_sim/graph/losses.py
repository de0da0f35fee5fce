"""The graph's loss counters, defined once: the simulator's end-of-run report and the
orchestrator's (``--max-loss``) both count with :class:`LossCounts`.

A sample is *lost* on a topic when no message with that sample's stamp arrived there
(duplicates and messages with other stamps do not count). ``max_loss`` below 1 is a
fraction of the expected samples, 1 or more a count; 0 allows none. No rclpy here.
"""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class LossCounts:
    """``expected`` samples per topic, ``received`` {topic: samples whose stamp arrived}."""

    expected: int
    received: dict[str, int] = field(default_factory=dict)

    def __post_init__(self):
        self.received = {"/" + t.lstrip("/"): int(n) for t, n in self.received.items()}   # '/topic' names

    def lost(self) -> dict[str, int]:
        """{topic: lost samples} of the topics that lost any."""
        return {t: self.expected - n for t, n in self.received.items() if n < self.expected}

    def allowed(self, max_loss: float) -> int:
        """Lost samples allowed per topic by ``max_loss`` (fraction < 1, else a count)."""
        if max_loss < 0:
            raise ValueError(f"max_loss must be >= 0, got {max_loss:g}")
        return int(max_loss * self.expected) if max_loss < 1 else int(max_loss)

    def exceeded(self, max_loss: float) -> dict[str, int]:
        """{topic: lost samples} of the topics that lost more than ``max_loss`` allows."""
        bound = self.allowed(max_loss)
        return {t: n for t, n in self.lost().items() if n > bound}

    def describe(self, counts: dict[str, int] | None = None) -> str:
        """'/fault_status 1560 of 2001 (78.0 %), ...' for ``counts`` (default: every loss)."""
        counts = self.lost() if counts is None else counts
        if not counts:
            return f"nothing lost ({self.expected} samples each)"
        return ", ".join(f"{t} {n} of {self.expected} ({100.0 * n / max(self.expected, 1):.1f} %)"
                         for t, n in counts.items())
