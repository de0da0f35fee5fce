"""How many IMU samples a lockstep run keeps in flight (``--lockstep-window``).

In lockstep the publisher of the samples (the simulator, or the bag player) waits for the
isolator's ``fault_status`` before it goes on. With a window of N it waits for the status of
the sample N back, so the three estimator stages work on consecutive samples at once (a
pipeline) instead of one after the other. Every node still gets every message, in the same
order, so the results are the same as with a window of 1, unless a node takes
``fault_status`` back:

* the wind EKF with ``wind_ekf.measurement: body_3d`` (it reads the declared fault), and
* the simulator with ``controller.reconfigure_on_failure: true`` (it drops the reported motor).

With more samples in flight they would see each status up to N - 1 samples later than
in-process, so ``auto`` is 1 there and :data:`AUTO_LOCKSTEP_WINDOW` otherwise.
"""
from __future__ import annotations

import logging
from typing import Any, Mapping

log = logging.getLogger("pifdi.lockstep")

#: ``--lockstep-window auto``: samples in flight when no node takes fault_status back
AUTO_LOCKSTEP_WINDOW = 8


def status_feedback(params: Mapping[str, Any], publisher: str = "bag_player") -> list[str]:
    """The nodes of a run with parameters ``params`` that take fault_status back, each as a
    short reason ([] when none does); ``publisher`` is the node that publishes the samples
    (``simulator`` or ``bag_player``: only the simulator reconfigures)."""
    why = []
    if params.get("wind_ekf.measurement") == "body_3d":
        why.append("the wind EKF takes fault_status back (wind_ekf.measurement body_3d)")
    if publisher == "simulator" and params.get("controller.reconfigure_on_failure"):
        why.append("the simulator reconfigures on fault_status (controller.reconfigure_on_failure)")
    return why


def lockstep_window(params: Mapping[str, Any], requested: str = "auto", publisher: str = "bag_player") -> int:
    """The ``lockstep_window`` parameter of ``publisher`` (``simulator`` or ``bag_player``)
    for ``--lockstep-window`` ``requested`` (``auto`` or a count): auto is 1 when a node takes
    fault_status back (:func:`status_feedback`), else :data:`AUTO_LOCKSTEP_WINDOW`; a count
    above 1 with that feedback is taken, with a warning. ValueError for a count outside the
    parameter's range or a word other than auto."""
    from ..schema import NODE_SCHEMAS
    spec = NODE_SCHEMAS[publisher].params["lockstep_window"]
    feedback = status_feedback(params, publisher)
    if requested == "auto":
        return 1 if feedback else AUTO_LOCKSTEP_WINDOW
    try:
        n = int(requested)
    except ValueError:
        n = None
    if n is None or not spec.min <= n <= spec.max:
        raise ValueError(f"--lockstep-window must be auto or a count of {spec.min}-{spec.max}, got {requested!r}")
    if n > 1 and feedback:
        log.warning("--lockstep-window %d: %s and sees it up to %d sample%s later than in-process",
                    n, "; ".join(feedback), n - 1, "" if n == 2 else "s")
    return n
