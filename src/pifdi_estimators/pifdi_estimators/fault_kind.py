"""The kind of a declared thrust fault, as ``pifdi_msgs/FaultStatus.fault_kind`` reports it.

The values are those of the message's ``KIND_*`` constants (checked by a test), so an
array of kinds from the isolator goes into the message as it is::

    NONE     = KIND_NONE              = 0   nothing declared
    LOSS     = KIND_LOSS              = 1   partial thrust loss (severity >= 0)
    GAIN     = KIND_GAIN              = 2   thrust gain, a bias (severity < 0; isolation.sign_test)
    COMPLETE = KIND_COMPLETE_FAILURE  = 3   loss >= isolation.complete_failure_fraction
"""
from __future__ import annotations

from enum import IntEnum


class FaultKind(IntEnum):
    """Fault kind; an ``int`` (numpy stores it as int64 in ``np.where`` and comparisons)."""

    NONE = 0
    LOSS = 1
    GAIN = 2
    COMPLETE = 3
