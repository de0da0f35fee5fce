"""The fault injections a pifdi bag records, read back from its run info and ``/log_events``.

Two kinds are known: ArduPilot SITL's RC passthrough of a motor channel (found by
pifdi-import from the log's PARM changes, in the bag's run info ``source.passthrough``) and
a fault-injection topic of PX4 simulation logs (RflySim's ``rfly_ctrl_lxl``), whose changes
pifdi-import writes to ``/log_events`` as WARN statuses "fault injection: ...". Used to end
the identification segment before the fault and by the log report.
"""
from __future__ import annotations

from typing import Any, Mapping

INJECTION_TEXT = "fault injection:"


def injections(run_info: Mapping[str, Any]) -> list[dict]:
    """The injections pifdi-import recorded in the run info: [{t_s, earliest_s, motors, source,
    text}], sorted (``earliest_s``: the injection lies in (earliest_s, t_s])."""
    return list((run_info.get("source") or {}).get("injections") or [])


def injection_times_s(bag, run_info: Mapping[str, Any]) -> list[float]:
    """Earliest log times [s] of the recorded fault injections, sorted (a bag of an older
    import: the passthroughs and the WARN "fault injection:" events of ``/log_events``)."""
    from pifdi_estimators.ros.conversions import stamp_s
    from ..graph.bags import bag_topics, decode_bag
    if "injections" in (run_info.get("source") or {}):
        return sorted(i["earliest_s"] for i in injections(run_info))
    out = [p["t_on_us"] * 1e-6 for p in (run_info.get("source") or {}).get("passthrough") or []]
    if "/log_events" in bag_topics(bag):
        for arr in decode_bag(bag, ["/log_events"])["/log_events"]:
            for s in arr.status:
                level = s.level if isinstance(s.level, int) else int.from_bytes(s.level, "little")
                if INJECTION_TEXT in s.message and level >= 1:    # a change (the first value is OK)
                    out.append(stamp_s(arr.header.stamp))
    return sorted(out)
