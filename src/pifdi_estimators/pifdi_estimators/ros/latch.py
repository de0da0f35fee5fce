"""The declared fault of the isolator node, held until it is cleared (:class:`FaultLatch`).

The isolator stage keeps its declaration only until it is reset, and the estimators are
reset when their inputs jump in time or when a stamp gap re-arms them; the node's
``fault_status`` keeps a declared fault (state, motor, kind, severity, detection time)
through that and through silent inputs, until its ``~/reset`` service clears it (or the
stage declares anew, which replaces it).
"""
from __future__ import annotations

FIELDS = ("faulty_motor", "fault_kind", "severity_fraction", "severity_n", "detection_time", "message")


class FaultLatch:
    """The last declared fault of a FaultStatus stream: :meth:`hold` each status the stage
    declared, :meth:`apply` to a status it did not, :meth:`clear` on ``~/reset``."""

    def __init__(self):
        self.fault: dict | None = None      # the FIELDS of the last status with ``detected``

    @property
    def active(self) -> bool:
        return self.fault is not None

    @property
    def message(self) -> str:
        return "" if self.fault is None else self.fault["message"]

    def hold(self, status) -> None:
        """Keep ``status``'s fault (a status the stage declared)."""
        self.fault = {k: getattr(status, k) for k in FIELDS}

    def apply(self, status, state: int | None = None) -> None:
        """Fill ``status`` (not declared by the stage) with the held fault: detected, its
        fields, state STATE_FAULT (or ``state``: STATE_NO_DATA while the inputs are silent);
        its message is left to the caller."""
        f = self.fault
        status.detected = True
        status.state = status.STATE_FAULT if state is None else state
        for k in FIELDS[:-1]:
            setattr(status, k, f[k])

    def clear(self) -> str:
        """Forget the fault; returns its message ("" when none was held)."""
        msg, self.fault = self.message, None
        return msg
