"""One input's header stamps at the edge of an estimator node (:class:`StampTimeline`):
order, forward gaps, jumps back and stray stamps.

The core takes dt from successive stamps, so a stamp that leaps forward (an input silent for
a while, a paused node, a bag with a cut) would be one huge step: a 1.5 s cut of the Case 1
bag declared a thrust fault on motor 2 that is not there. A leap either way is therefore a
*discontinuity*: the estimators are re-armed, but only once the input has stayed on the new
timeline for a few samples, so that one stray message (a wall-clock stamp among simulation
stamps) is dropped instead of resetting the node.
"""
from __future__ import annotations

from typing import Any

ACCEPT, DROP_ORDER, PENDING, RESET = "accept", "drop_order", "pending", "reset"


class StampTimeline:
    """The stamps [ns] of one input; :meth:`classify` says what to do with the next one.

    * in order, ``0 < ns - last <= gap_ns``: ACCEPT (``last_ns`` moves);
    * a duplicate, or a step back of at most ``jump_ns``: DROP_ORDER;
    * a step forward of more than ``gap_ns`` or back by more than ``jump_ns``: the sample
      opens (or continues) a candidate timeline and is held back with its ``payload``
      (PENDING, in ``pending``). Once ``persist`` consecutive samples are on it (each after
      the previous one by at most ``gap_ns``), RESET: the caller re-arms the estimators,
      :meth:`clear` s every input and feeds the held samples again, as the start of the new
      timeline. A sample in order on the old timeline first drops the held ones as stray
      stamps (``strays``).

    Only accepted samples move ``last_ns``; the edge rejects bad samples before they come
    here. ``gap_ns=None``: no forward limit (an input held, not paired: the battery).
    """

    def __init__(self, gap_ns: int | None, jump_ns: int, persist: int):
        self.gap_ns = gap_ns
        self.jump_ns = int(jump_ns)
        self.persist = max(1, int(persist))
        self.last_ns: int | None = None
        self.pending: list[tuple[int, Any]] = []     # (stamp, payload) of the candidate timeline
        self.strays = 0                    # candidate stamps dropped: the stream went on
        self.last_stray_ns: int | None = None

    def clear(self) -> None:
        """Forget the timeline (a reset): the next sample is accepted as it comes."""
        self.last_ns = None
        self.pending = []

    def _in_step(self, d: int) -> bool:
        return d > 0 and (self.gap_ns is None or d <= self.gap_ns)

    def _drop_pending(self) -> None:
        self.strays += len(self.pending)
        self.last_stray_ns = self.pending[-1][0]
        self.pending = []

    def classify(self, ns: int, payload: Any = None) -> str:
        last = self.last_ns
        if last is None:
            self.last_ns = ns
            return ACCEPT
        d = ns - last
        if self._in_step(d):
            if self.pending:
                self._drop_pending()
            self.last_ns = ns
            return ACCEPT
        if d <= 0 and -d <= self.jump_ns:
            return DROP_ORDER
        p = self.pending
        if p and self._in_step(ns - p[-1][0]):
            p.append((ns, payload))
        else:
            if p:
                self._drop_pending()
            self.pending = p = [(ns, payload)]
        return RESET if len(p) >= self.persist else PENDING

    def discontinuity(self) -> tuple[str, float]:
        """("forward" | "back", size [s]) of the pending timeline from ``last_ns``."""
        d = self.pending[0][0] - self.last_ns
        return ("forward" if d > 0 else "back"), abs(d) * 1e-9
