"""What an input's values and frames may be, at the edge of an estimator node.

:class:`InputLimits` (``input_limits.*``): per-quantity bounds on the arrays an extractor
returns, far above anything a multirotor measures or commands, so that a value no sensor or
controller gives (a torque of 1e308 N m passes a finiteness check and made "complete failure
... inf %") is rejected with its reason; NaN and inf fail the same comparison.
:class:`FrameCheck` (``frame_check``, ``body_frame_ids``, ``world_frame_ids``): the header
``frame_id`` (and the odometry's ``child_frame_id``) against the configured frame names.
"""
from __future__ import annotations

from typing import Any, Callable, Mapping, Sequence

import numpy as np

NONFINITE, IMPLAUSIBLE, MALFORMED, FRAME = "nonfinite", "implausible", "malformed", "frame"

#: quantity -> (parameter, unit, what); ``command_wrench`` is the core's [T, tau] (1, 4)
QUANTITIES = {
    "angular_rate": ("input_limits.angular_rate_rad_s", "rad/s", "gyro rate"),
    "specific_force": ("input_limits.specific_force_m_s2", "m/s^2", "specific force"),
    "velocity": ("input_limits.velocity_m_s", "m/s", "velocity"),
    "torque": ("input_limits.torque_n_m", "N m", "torque"),
    "thrust": ("input_limits.thrust_n", "N", "thrust"),
    "motor_thrust": ("input_limits.motor_thrust_n", "N", "motor thrust"),
    "quaternion": ("input_limits.quaternion_norm_tolerance", "-", "attitude quaternion norm - 1"),
}
LIMIT_PARAMS = tuple(p for p, _, _ in QUANTITIES.values())

Check = Callable[[Any], "tuple[str, str] | None"]


class InputLimits:
    """The bounds of ``input_limits.*`` and, per input, a check of its extracted arrays."""

    def __init__(self, opts: Mapping[str, Any]):
        self.bound = {q: float(opts[p]) for q, (p, _, _) in QUANTITIES.items()}

    def _bounds(self, quantity: str):
        if quantity == "command_wrench":
            return np.array([self.bound["thrust"]] + 3 * [self.bound["torque"]])
        return None if quantity in ("finite", "quaternion") else self.bound[quantity]

    def _reason(self, quantity: str, a) -> tuple[str, str]:
        a = np.asarray(a, dtype=float)
        if not np.all(np.isfinite(a)):
            return NONFINITE, "NaN or infinite value"
        if quantity == "quaternion":
            n = float(np.sqrt((a * a).sum()))
            return IMPLAUSIBLE, (f"attitude quaternion of norm {n:.3g}, off 1 by more than "
                                 f"input_limits.quaternion_norm_tolerance ({self.bound['quaternion']:g})")
        if quantity == "command_wrench":
            flat = a.reshape(-1, 4)
            if np.any(np.abs(flat[:, 0]) > self.bound["thrust"]):
                quantity, a = "thrust", flat[:, 0]
            else:
                quantity, a = "torque", flat[:, 1:]
        param, unit, what = QUANTITIES[quantity]
        worst = float(a.reshape(-1)[np.argmax(np.abs(a))])
        return IMPLAUSIBLE, f"{what} {worst:.3g} {unit} beyond {param} ({self.bound[quantity]:g} {unit})"

    def check(self, quantities: Sequence[str]) -> Check:
        """``check(value) -> None | (category, reason)`` for an extractor returning one array
        per name of ``quantities`` (a tuple of them, or the array itself for one name);
        ``finite`` only checks finiteness."""
        specs = tuple((q, self._bounds(q)) for q in quantities)
        tol = self.bound["quaternion"]
        reason = self._reason

        # (the array methods, not np.all: on the inputs' few values its Python wrapper costs
        # several times the comparison, and this runs for every input message)
        def check(value):
            arrays = value if isinstance(value, tuple) else (value,)
            for a, (q, b) in zip(arrays, specs):
                if b is not None:
                    if not (np.abs(a) <= b).all():
                        return reason(q, a)
                elif q == "quaternion":
                    if not abs(float(np.sqrt((a * a).sum())) - 1.0) <= tol:
                        return reason(q, a)
                elif not np.isfinite(a).all():
                    return NONFINITE, "NaN or infinite value"
            return None
        return check


def finite_check(value) -> tuple[str, str] | None:
    """The check of an input without declared quantities: every value finite."""
    arrays = value if isinstance(value, tuple) else (value,)
    return None if all(np.isfinite(a).all() for a in arrays) else (NONFINITE, "NaN or infinite value")


FRAME_MODES = ("warn", "reject", "off")


class FrameCheck:
    """``frame_id`` of an input's messages against the configured body / world frame names.

    ``mode`` warn: a mismatch is counted and shown (WARN) but the sample is used; reject: the
    sample is dropped. :meth:`make` gives None with ``frame_check: off`` (no check at all)."""

    def __init__(self, mode: str, body: Sequence[str], world: Sequence[str]):
        self.mode = mode
        self.reject = mode == "reject"
        self.names = {"body": frozenset(body), "world": frozenset(world)}
        self.param = {"body": "body_frame_ids", "world": "world_frame_ids"}

    @classmethod
    def make(cls, opts: Mapping[str, Any]) -> "FrameCheck | None":
        mode = str(opts.get("frame_check", "off"))
        if mode == "off":
            return None
        return cls(mode, opts["body_frame_ids"], opts["world_frame_ids"])

    def _bad(self, what: str, fid: str, kind: str) -> str:
        return f"{what} '{fid}' is not in {self.param[kind]} ({', '.join(sorted(self.names[kind]))})"

    def check(self, frames: str | tuple[str, str]) -> Callable[[Any], str | None]:
        """``check(msg) -> None | reason`` for an input whose header is in frame ``frames``
        (``body`` or ``world``), or (header frame, child frame) for odometry."""
        head, child = (frames, None) if isinstance(frames, str) else frames
        head_ok, child_ok = self.names[head], None if child is None else self.names[child]
        bad = self._bad

        def check(msg):
            fid = msg.header.frame_id
            if fid not in head_ok:
                return bad("frame_id", fid, head)
            if child_ok is not None and msg.child_frame_id not in child_ok:
                return bad("child_frame_id", msg.child_frame_id, child)
            return None
        return check
