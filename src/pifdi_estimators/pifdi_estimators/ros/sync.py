"""The estimator nodes' inputs at the edge: exact-stamp pairing (:class:`StampSync`) and
the per-input checks, counts and health (:class:`InputFrontEnd`)."""
from __future__ import annotations

from collections import OrderedDict, deque
from typing import Any, Callable, Iterable, Mapping

import numpy as np

from .conversions import stamp_ns
from .diagnostics import OK, STALE, WARN, ThrottledLog


class StampSync:
    """Pair the inputs of several topics by header stamp.

    ``mode="exact"`` (an exact-time synchronizer, for the pifdi graph and its bags):
    ``add(key, ns, value)`` stores ``value`` (the arrays extracted from a message) under
    stamp ``ns``; once every key has a value with that stamp, ``callback(ns, {key: value})``
    runs, and every older incomplete set is discarded (counted in ``dropped``). At most
    ``max_pending`` stamps are buffered. Values older than the last completed set are
    discarded too.

    ``mode="latest"`` (for autopilot topics, which carry their own stamps): the keys in
    ``held`` (odometry, commands) are kept as their latest values; the other keys are paired
    exactly as above, and a completed set takes, of each held key, the latest value stamped
    at or before its own stamp (the earliest one kept when all are later), if it is at most
    ``max_age_ns`` away (else the set is dropped and counted). The outputs carry the stamp of
    the exactly paired inputs (the IMU's). A held value stamped after the set is not taken
    while an earlier one is there: in a graph the commands (straight from the source) reach
    the isolator before the disturbance of the same IMU sample (through the DOB), and
    taking the newest made the graph's severity differ from the in-process run's.
    """

    HELD_KEYS = ("odom", "cmd", "motors")
    HELD_HISTORY = 8         # held values kept per key (a set waits for at most a few of them)

    def __init__(self, keys: Iterable[str], callback: Callable[[int, dict], None], max_pending: int = 50,
                 mode: str = "exact", max_age_ns: int = 50_000_000):
        self.all_keys = tuple(keys)
        self.mode = mode
        self.held = tuple(k for k in self.all_keys if mode == "latest" and k in self.HELD_KEYS)
        self.keys = tuple(k for k in self.all_keys if k not in self.held)
        self.user_callback = callback
        self.callback = self._with_held if self.held else callback
        self.max_age_ns = int(max_age_ns)
        self.max_pending = int(max_pending)
        self.latest: dict[str, tuple[int, Any]] = {}     # key -> the last (ns, value) received
        self.history: dict[str, deque] = {}             # key -> the last HELD_HISTORY (ns, value)
        self.reset()
        self.dropped = 0
        self.completed = 0

    def _held_at(self, key: str, ns: int):
        """(stamp, value) of ``key`` for a set stamped ``ns``: the latest at or before ``ns``, else the earliest."""
        hist = self.history.get(key)
        if not hist:
            return None
        return next((got for got in reversed(hist) if got[0] <= ns), hist[0])

    def _with_held(self, ns: int, slot: dict) -> None:
        for k in self.held:
            got = self._held_at(k, ns)
            if got is None or abs(ns - got[0]) > self.max_age_ns:
                self.dropped += 1
                return
            slot[k] = got[1]
        self.user_callback(ns, slot)

    def reset(self) -> None:
        self.pending: "OrderedDict[int, dict]" = OrderedDict()
        self.last_ns: int | None = None

    def add(self, key: str, ns: int, value) -> None:
        if key in self.held:
            self.latest[key] = (ns, value)
            self.history.setdefault(key, deque(maxlen=self.HELD_HISTORY)).append((ns, value))
            return
        if self.last_ns is not None and ns <= self.last_ns:
            self.dropped += 1
            return
        slot = self.pending.get(ns)
        if slot is None:
            slot = self.pending[ns] = {}
            if len(self.pending) > 1 and ns < next(reversed(self.pending)):
                self.pending = OrderedDict(sorted(self.pending.items()))
            while len(self.pending) > self.max_pending:
                self.pending.popitem(last=False)
                self.dropped += 1
        slot[key] = value
        if len(slot) == len(self.keys):
            while self.pending:
                k, s = self.pending.popitem(last=False)
                if k == ns:
                    break
                self.dropped += 1
            self.last_ns = ns
            self.completed += 1
            self.callback(ns, slot)


class _InputStats:
    def __init__(self, topic: str):
        self.topic = topic
        self.received = 0
        self.accepted = 0
        self.rejected_nonfinite = 0
        self.dropped_order = 0
        self.last_ns: int | None = None
        self.last_wall: float | None = None
        self.win_n = 0                      # accepted in the current diagnostic window
        self.win_first_ns: int | None = None
        self.win_last_ns: int | None = None
        self.win_problems = 0               # rejected / dropped in the window
        self.rate_hz: float | None = None


class InputFrontEnd:
    """Every input of one estimator node, at the edge, before the core:

    * stamps: a duplicate or out-of-order stamp (per input) is dropped and counted; a jump
      back by more than ``stamp_reset_jump_s`` calls ``on_reset`` (the node resets its
      stages) and starts afresh;
    * values: ``extract(msg)`` turns a message into arrays (frame conversion included); a
      sample with a NaN / infinite value (or a malformed message) is rejected and counted,
      with a throttled warning; it never reaches the core;
    * pairing by exact stamp (:class:`StampSync`), then ``on_set(ns, {key: arrays})``;
    * health per input for /diagnostics: STALE after ``stale_timeout_s`` without a message
      (wall time), WARN when the stamp rate is off ``rate_hz`` by more than
      ``rate_tolerance`` or samples were rejected / dropped in the last period.

    ``side`` {key: input} are inputs outside the pairing (the battery voltage): checked and
    counted the same way, then ``input.update(ns, value)`` at once (the node holds the latest
    value); no expected rate; their silence shows in their own status (``input.annotate(level,
    message, kv)`` adds to it) but not in :meth:`stale_inputs`; ``input.reset()`` on a reset.
    """

    def __init__(self, inputs: Mapping[str, tuple[str, Callable]], on_set: Callable[[int, dict], None],
                 on_reset: Callable[[], None], opts: Mapping[str, Any], rate_hz: float, log: ThrottledLog,
                 side: Mapping[str, Any] | None = None):
        self.inputs = dict(inputs)             # key -> (topic, extract)
        self.side = dict(side or {})
        self.stats = {k: _InputStats(t) for k, (t, _) in self.inputs.items()}
        self.sync = StampSync([k for k in self.inputs if k not in self.side], on_set,
                              int(opts.get("sync_queue_size", 50)),
                              mode=str(opts.get("sync_mode", "exact")),
                              max_age_ns=int(float(opts.get("sync_max_age_s", 0.05)) * 1e9))
        self.on_reset = on_reset
        self.jump_ns = int(float(opts.get("stamp_reset_jump_s", 1.0)) * 1e9)
        self.stale_s = float(opts.get("stale_timeout_s", 2.0))
        self.rate_hz = float(rate_hz)
        self.rate_tol = float(opts.get("rate_tolerance", 0.25))
        self.resets = 0
        self.log = log

    def set_topic(self, key: str, topic: str) -> None:
        self.stats[key].topic = topic

    def push(self, key: str, msg, now: float | None = None) -> None:
        import time
        st = self.stats[key]
        st.received += 1
        st.last_wall = time.monotonic() if now is None else now
        try:
            ns = stamp_ns(msg.header.stamp)
        except AttributeError:
            ns = None
        if ns is not None and st.last_ns is not None and ns <= st.last_ns:
            back = st.last_ns - ns
            if back > self.jump_ns:
                self.reset(f"stamp of '{st.topic}' jumped back by {back * 1e-9:.3f} s "
                           f"({st.last_ns * 1e-9:.3f} -> {ns * 1e-9:.3f} s)")
            else:
                st.dropped_order += 1
                st.win_problems += 1
                what = "duplicate" if back == 0 else "out-of-order"
                self.log.warn(f"order-{key}", f"'{st.topic}': {what} stamp {ns * 1e-9:.4f} s dropped "
                                              f"(last {st.last_ns * 1e-9:.4f} s; {st.dropped_order} so far)")
                return
        try:
            value = self.inputs[key][1](msg)
            arrays = value if isinstance(value, tuple) else (value,)
            finite = all(np.all(np.isfinite(a)) for a in arrays)
            reason = "NaN or infinite value"
        except (ValueError, TypeError, AttributeError, IndexError) as exc:
            finite, reason = False, str(exc)
        if ns is None or not finite:
            st.rejected_nonfinite += 1
            st.win_problems += 1
            self.log.warn(f"bad-{key}", f"'{st.topic}': sample rejected ({reason if ns is not None else 'no stamp'})"
                                        f"{f' at {ns * 1e-9:.4f} s' if ns is not None else ''}; "
                                        f"{st.rejected_nonfinite} rejected so far")
            if ns is not None:
                st.last_ns = ns
            return
        st.last_ns = ns
        st.accepted += 1
        st.win_n += 1
        if st.win_first_ns is None:
            st.win_first_ns = ns
        st.win_last_ns = ns
        side = self.side.get(key)
        if side is not None:
            side.update(ns, value)
        else:
            self.sync.add(key, ns, value)

    def reset(self, why: str) -> None:
        self.resets += 1
        self.log.warn("reset", f"{why}: estimators reset (reset {self.resets})")
        for st in self.stats.values():
            st.last_ns = None
            st.win_n, st.win_first_ns, st.win_last_ns = 0, None, None
        self.sync.reset()
        for side in self.side.values():
            side.reset()
        self.on_reset()

    def is_stale(self, key: str, now: float) -> bool:
        st = self.stats[key]
        return st.last_wall is None or now - st.last_wall > self.stale_s

    def stale_inputs(self, now: float) -> list[str]:
        """The paired inputs silent for ``stale_timeout_s`` (side inputs excluded)."""
        return [st.topic for k, st in self.stats.items() if k not in self.side and self.is_stale(k, now)]

    def ever_received(self) -> bool:
        return any(st.received for st in self.stats.values())

    def input_levels(self, now: float, roll_window: bool = True) -> list[tuple[int, str, str, list]]:
        """One (level, topic, message, [(key, value)]) per input; closes the rate window."""
        out = []
        for k, st in self.stats.items():
            if st.win_n >= 2 and st.win_last_ns > st.win_first_ns:
                st.rate_hz = (st.win_n - 1) / ((st.win_last_ns - st.win_first_ns) * 1e-9)
            problems, expected = [], None if k in self.side else self.rate_hz
            if st.last_wall is None:
                level, problems = STALE, ["no message yet"]
            elif now - st.last_wall > self.stale_s:
                level, problems = STALE, [f"no message for {now - st.last_wall:.1f} s"]
            else:
                level = OK
                if expected and st.rate_hz is not None and abs(st.rate_hz / expected - 1.0) > self.rate_tol:
                    level = WARN
                    problems.append(f"rate {st.rate_hz:.1f} Hz, expected {expected:.1f} Hz")
                if st.win_problems:
                    level = WARN
                    problems.append(f"{st.win_problems} samples rejected or dropped")
            msg = "; ".join(problems) if problems else "ok"
            kv = [("topic", st.topic), ("rate_hz", f"{st.rate_hz:.2f}" if st.rate_hz is not None else "none"),
                  ("expected_rate_hz", f"{expected:.2f}" if expected else "none"), ("received", str(st.received)),
                  ("rejected_nonfinite", str(st.rejected_nonfinite)), ("dropped_out_of_order", str(st.dropped_order)),
                  ("resets", str(self.resets)),
                  ("last_stamp", f"{st.last_ns * 1e-9:.4f}" if st.last_ns is not None else "none")]
            if k in self.side:
                level, msg, kv = self.side[k].annotate(level, msg, kv)
            out.append((level, st.topic, msg, kv))
            if roll_window:
                st.win_problems = 0
                if st.win_last_ns is not None:
                    st.win_n, st.win_first_ns = 1, st.win_last_ns
        return out
