"""The estimator nodes' inputs at the edge: exact-stamp pairing (:class:`StampSync`) and
the per-input checks, counts and health (:class:`InputFrontEnd`)."""
from __future__ import annotations

import time
from collections import OrderedDict, deque
from typing import Any, Callable, Iterable, Mapping

from .conversions import stamp_ns
from .diagnostics import OK, STALE, WARN, ThrottledLog
from .parameters import edge_defaults
from .plausibility import FRAME, IMPLAUSIBLE, LIMIT_PARAMS, MALFORMED, NONFINITE, FrameCheck, InputLimits, finite_check
from .stamps import ACCEPT, DROP_ORDER, PENDING, StampTimeline

#: the edge parameters of the checks here, which every estimator node declares
EDGE_CHECKS = ("stamp_reset_jump_s", "stamp_gap_reset_s", "stamp_jump_samples", "frame_check", "body_frame_ids",
               "world_frame_ids") + LIMIT_PARAMS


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
    """One input at the edge: its timeline, its checks and its counts (totals and the
    current diagnostic window)."""

    def __init__(self, topic: str, timeline: StampTimeline, check: Callable, frame: Callable | None):
        self.topic = topic
        self.timeline = timeline
        self.check = check                  # extracted value -> None | (category, reason)
        self.frame = frame                  # message -> None | reason; None: frames not checked
        self.received = 0
        self.accepted = 0
        self.rejected = {NONFINITE: 0, IMPLAUSIBLE: 0, FRAME: 0}    # malformed counts as non-finite
        self.frame_mismatches = 0           # frame_check warn: counted, the sample used
        self.dropped_order = 0
        self.strays_seen = 0                # of timeline.strays
        self.last_wall: float | None = None
        self.last_reason: str | None = None
        self.rate_hz: float | None = None
        self.win_n = 0                      # accepted in the current diagnostic window
        self.win_first_ns: int | None = None
        self.win_last_ns: int | None = None
        self.roll()

    def roll(self) -> None:
        """Start a new diagnostic window of problems."""
        self.win_problems = 0               # rejected / dropped in the window
        self.win_reasons: dict[str, str] = {}
        self.win_strays = 0
        self.win_frame: tuple[int, str] | None = None
        self.win_notes: list[str] = []

    @property
    def last_ns(self) -> int | None:
        """The last accepted stamp [ns] (None before the first, and after a reset)."""
        return self.timeline.last_ns

    @property
    def rejected_nonfinite(self) -> int:
        return self.rejected[NONFINITE]

    def events(self) -> list[str]:
        """The window's problems in words."""
        out = []
        if self.win_problems:
            why = "; ".join(self.win_reasons.values())
            out.append(f"{self.win_problems} samples rejected or dropped" + (f" ({why})" if why else ""))
        if self.win_strays:
            out.append(f"{self.win_strays} stray stamps dropped (last {self.timeline.last_stray_ns * 1e-9:.3f} s)")
        if self.win_frame:
            out.append(f"{self.win_frame[0]} frame mismatches ({self.win_frame[1]})")
        return out + self.win_notes

    def values(self, expected: float | None, resets: int, last_reset: str | None) -> list[tuple[str, str]]:
        return [("topic", self.topic), ("rate_hz", f"{self.rate_hz:.2f}" if self.rate_hz is not None else "none"),
                ("expected_rate_hz", f"{expected:.2f}" if expected else "none"), ("received", str(self.received)),
                ("rejected_nonfinite", str(self.rejected[NONFINITE])),
                ("rejected_implausible", str(self.rejected[IMPLAUSIBLE])),
                ("rejected_frame", str(self.rejected[FRAME])), ("frame_mismatches", str(self.frame_mismatches)),
                ("dropped_out_of_order", str(self.dropped_order)), ("stray_stamps", str(self.timeline.strays)),
                ("resets", str(resets)), ("last_reset", last_reset or "none"),
                ("last_rejection", self.last_reason or "none"),
                ("last_stamp", f"{self.last_ns * 1e-9:.4f}" if self.last_ns is not None else "none")]


class InputFrontEnd:
    """Every input of one estimator node, at the edge, before the core:

    * values: ``extract(msg)`` turns a message into arrays (frame conversion included); a
      sample with a NaN / infinite value, a value beyond its ``input_limits.*`` bound
      (``quantities[key]``: one quantity name per array, :class:`~.plausibility.InputLimits`)
      or a malformed message is rejected and counted with its reason, with a throttled
      warning; it never reaches the core, nor the input's clock. ``frames[key]`` (``body``,
      ``world`` or (header, child) for odometry) checks the header's frame_id
      (``frame_check``: warn, reject or off);
    * stamps (:class:`~.stamps.StampTimeline`, per input): a duplicate or a step back of at
      most ``stamp_reset_jump_s`` is dropped and counted; a step forward beyond
      ``stamp_gap_reset_s`` or back beyond ``stamp_reset_jump_s`` calls ``on_reset`` (the node
      re-arms its stages) and starts afresh, once ``stamp_jump_samples`` samples are on the
      new timeline; fewer, followed by the old timeline, are dropped as stray stamps;
    * pairing by exact stamp (:class:`StampSync`), then ``on_set(ns, {key: arrays})``;
    * health per input for /diagnostics: STALE after ``stale_timeout_s`` without a message
      (wall time), WARN when the stamp rate is off ``rate_hz`` by more than
      ``rate_tolerance`` or samples were rejected / dropped / stray, a frame did not match or
      the estimators were re-armed in the last period (each named with its reason).

    ``side`` {key: input} are inputs outside the pairing (the battery voltage): checked and
    counted the same way (no forward-gap limit), then ``input.update(ns, value)`` at once (the
    node holds the latest value); no expected rate; their silence shows in their own status
    (``input.annotate(level, message, kv)`` adds to it) but not in :meth:`stale_inputs`;
    ``input.reset()`` on a reset.
    """

    def __init__(self, inputs: Mapping[str, tuple[str, Callable]], on_set: Callable[[int, dict], None],
                 on_reset: Callable[[], None], opts: Mapping[str, Any], rate_hz: float, log: ThrottledLog,
                 side: Mapping[str, Any] | None = None, quantities: Mapping[str, tuple] | None = None,
                 frames: Mapping[str, Any] | None = None):
        o = {**edge_defaults(), **opts}
        self.inputs = dict(inputs)             # key -> (topic, extract)
        self.side = dict(side or {})
        self.sync = StampSync([k for k in self.inputs if k not in self.side], on_set, int(o["sync_queue_size"]),
                              mode=str(o["sync_mode"]), max_age_ns=int(float(o["sync_max_age_s"]) * 1e9))
        self.on_reset = on_reset
        self.jump_ns = int(float(o["stamp_reset_jump_s"]) * 1e9)
        self.gap_ns = int(float(o["stamp_gap_reset_s"]) * 1e9)
        self.stale_s = float(o["stale_timeout_s"])
        self.rate_hz = float(rate_hz)
        self.rate_tol = float(o["rate_tolerance"])
        self.frames = FrameCheck.make(o)       # None: frame_check off
        self.stats = self._input_stats(o, dict(quantities or {}), dict(frames or {}))
        self.resets = 0
        self.last_reset: str | None = None
        self.log = log

    def _input_stats(self, o, quantities, frames) -> dict[str, _InputStats]:
        limits, persist = InputLimits(o), int(o["stamp_jump_samples"])
        out = {}
        for k, (topic, _) in self.inputs.items():
            timeline = StampTimeline(None if k in self.side else self.gap_ns, self.jump_ns, persist)
            check = limits.check(quantities[k]) if k in quantities else finite_check
            frame = self.frames.check(frames[k]) if self.frames is not None and k in frames else None
            out[k] = _InputStats(topic, timeline, check, frame)
        return out

    def set_topic(self, key: str, topic: str) -> None:
        self.stats[key].topic = topic

    def push(self, key: str, msg, now: float | None = None) -> None:
        st = self.stats[key]
        st.received += 1
        st.last_wall = time.monotonic() if now is None else now
        ns, value = self._checked(key, st, msg)
        if value is None:
            return
        verdict = st.timeline.classify(ns, value)
        if st.timeline.strays != st.strays_seen:
            self._strays(key, st, ns)
        if verdict is ACCEPT:
            self._accept(key, st, ns, value)
        elif verdict is DROP_ORDER:
            self._drop_order(key, st, ns)
        elif verdict is not PENDING:
            self._new_timeline(key, st, ns)

    def _accept(self, key: str, st: _InputStats, ns: int, value) -> None:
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

    def _checked(self, key: str, st: _InputStats, msg) -> tuple[int | None, Any]:
        """(stamp [ns], extracted value); value None: the sample was rejected (and counted)."""
        try:
            ns = stamp_ns(msg.header.stamp)
        except AttributeError:
            ns = None
        try:
            value = self.inputs[key][1](msg)
            bad = st.check(value)
        except (ValueError, TypeError, AttributeError, IndexError) as exc:
            value, bad = None, (MALFORMED, str(exc))
        if bad is None and ns is None:
            bad = (MALFORMED, "no stamp")
        if bad is None and st.frame is not None:
            wrong = st.frame(msg)
            if wrong is not None:
                if self.frames.reject:
                    bad = (FRAME, wrong)
                else:
                    self._frame_mismatch(key, st, wrong)
        if bad is not None:
            self._reject(key, st, ns, bad)
            return ns, None
        return ns, value

    def _reject(self, key: str, st: _InputStats, ns: int | None, bad: tuple[str, str]) -> None:
        category, reason = bad
        bucket = NONFINITE if category == MALFORMED else category
        st.rejected[bucket] += 1
        st.win_problems += 1
        st.last_reason = st.win_reasons[bucket] = reason
        at = f" at {ns * 1e-9:.4f} s" if ns is not None else ""
        self.log.warn(f"bad-{key}", f"'{st.topic}': sample rejected ({reason}){at}; "
                                    f"{sum(st.rejected.values())} rejected so far")

    def _frame_mismatch(self, key: str, st: _InputStats, reason: str) -> None:
        st.frame_mismatches += 1
        st.win_frame = ((st.win_frame[0] if st.win_frame else 0) + 1, reason)
        self.log.warn(f"frame-{key}", f"'{st.topic}': {reason} (frame_check warn: the sample is used; "
                                      f"{st.frame_mismatches} so far)")

    def _strays(self, key: str, st: _InputStats, ns: int) -> None:
        tl = st.timeline
        st.win_strays += tl.strays - st.strays_seen
        st.strays_seen = tl.strays
        self.log.warn(f"stray-{key}", f"'{st.topic}': {tl.strays} stray stamps dropped so far (last "
                                      f"{tl.last_stray_ns * 1e-9:.3f} s, off the input's timeline at "
                                      f"{(tl.last_ns if tl.last_ns is not None else ns) * 1e-9:.3f} s)")

    def _drop_order(self, key: str, st: _InputStats, ns: int) -> None:
        st.dropped_order += 1
        st.win_problems += 1
        what = "duplicate" if ns == st.last_ns else "out-of-order"
        self.log.warn(f"order-{key}", f"'{st.topic}': {what} stamp {ns * 1e-9:.4f} s dropped "
                                      f"(last {st.last_ns * 1e-9:.4f} s; {st.dropped_order} so far)")

    def _new_timeline(self, key: str, st: _InputStats, ns: int) -> None:
        """``key`` stayed on a new timeline for ``stamp_jump_samples`` samples: reset the
        estimators, then feed every input's samples held on it (within a gap of it), held
        inputs first (latest pairing), in their order."""
        direction, size_s = st.timeline.discontinuity()
        first, n = st.timeline.pending[0][0], len(st.timeline.pending)
        jumped = "jumped forward" if direction == "forward" else "jumped back"
        st.win_notes.append(f"stamps {jumped} by {size_s:.3f} s at {first * 1e-9:.3f} s: estimators re-armed")
        held = {k: s.timeline.pending for k, s in self.stats.items()}
        self.reset(f"stamps of '{st.topic}' {jumped} by {size_s:.3f} s ({st.last_ns * 1e-9:.3f} -> "
                   f"{first * 1e-9:.3f} s, {n} samples on)")
        lo, hi = first - self.gap_ns, ns + self.gap_ns
        for k in sorted(held, key=lambda k: k not in self.sync.held):
            s = self.stats[k]
            for n_k, value in held[k]:
                if lo <= n_k <= hi and s.timeline.classify(n_k, value) is ACCEPT:
                    self._accept(k, s, n_k, value)

    def reset(self, why: str) -> None:
        self.resets += 1
        self.last_reset = why
        self.log.warn("reset", f"{why}: estimators reset and re-armed (reset {self.resets})")
        for st in self.stats.values():
            st.timeline.clear()
            st.win_n, st.win_first_ns, st.win_last_ns = 0, None, None
        self.sync.reset()
        for side in self.side.values():
            side.reset()
        self.on_reset()

    def set_stale_timeout(self, stale_s: float) -> None:
        """A new ``stale_timeout_s`` [s, wall], in force from the next health check."""
        if not 0 < float(stale_s) < float("inf"):
            raise ValueError(f"stale_timeout_s must be finite and > 0 s, got {stale_s}")
        self.stale_s = float(stale_s)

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
            events = st.events()
            if st.last_wall is None:
                level, problems = STALE, ["no message yet"]
            elif now - st.last_wall > self.stale_s:
                level, problems = STALE, [f"no message for {now - st.last_wall:.1f} s"]
            else:
                level = WARN if events else OK
                if expected and st.rate_hz is not None and abs(st.rate_hz / expected - 1.0) > self.rate_tol:
                    level = WARN
                    problems.append(f"rate {st.rate_hz:.1f} Hz, expected {expected:.1f} Hz")
            problems += events
            msg = "; ".join(problems) if problems else "ok"
            kv = st.values(expected, self.resets, self.last_reset)
            if k in self.side:
                level, msg, kv = self.side[k].annotate(level, msg, kv)
            out.append((level, st.topic, msg, kv))
            if roll_window:
                st.roll()
                if st.win_last_ns is not None:
                    st.win_n, st.win_first_ns = 1, st.win_last_ns
        return out
