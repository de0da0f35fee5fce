"""The estimator nodes' edge against bad time and bad values, in process (real messages, the
real estimator classes the nodes wrap; the same cases through node processes over DDS are in
test_bad_input.py): stamp gaps and jumps re-arm only when they persist, stray stamps are
dropped and counted, rejected samples never move the clock, implausible values and foreign
frames are named, and the isolator keeps a declared fault until ``clear_fault`` (~/reset)."""
from __future__ import annotations

import logging
import math
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bad_input_helpers as bi  # noqa: E402

from pifdi_estimators.ros.stamps import ACCEPT, DROP_ORDER, PENDING, RESET, StampTimeline  # noqa: E402

S = 1_000_000_000           # 1 s [ns]
MS2 = 2_000_000             # 2 ms [ns]


def _timeline(persist=3):
    return StampTimeline(gap_ns=S // 2, jump_ns=S, persist=persist)


def test_a_stray_stamp_either_way_is_dropped_and_counted_not_a_reset():
    tl = _timeline()
    assert [tl.classify(k * MS2) for k in range(3)] == [ACCEPT] * 3
    assert tl.classify(1_700_000_000 * S) == PENDING            # a wall-clock stamp among sim stamps
    assert tl.classify(3 * MS2) == ACCEPT and tl.strays == 1 and tl.last_ns == 3 * MS2
    assert tl.classify(-10 * S) == PENDING                      # far back
    assert tl.classify(4 * MS2) == ACCEPT and tl.strays == 2
    assert tl.classify(4 * MS2) == DROP_ORDER                   # a duplicate, as before
    assert tl.classify(3 * MS2) == DROP_ORDER                   # a small step back, as before


def test_a_gap_or_a_jump_back_resets_once_it_persists():
    tl = _timeline()
    tl.classify(0)
    assert tl.classify(S // 2) == ACCEPT                        # a step of stamp_gap_reset_s: in order
    got = [tl.classify(S + S // 2 + 1 + k * MS2, k) for k in range(3)]
    assert got == [PENDING, PENDING, RESET]
    assert [p for _, p in tl.pending] == [0, 1, 2]              # the held samples, for the caller to feed
    assert tl.discontinuity() == ("forward", 1.000000001)
    tl = _timeline()
    tl.classify(10 * S)
    assert [tl.classify(k * MS2) for k in range(3)] == [PENDING, PENDING, RESET]
    assert tl.discontinuity() == ("back", 10.0)
    tl = _timeline(persist=1)                                   # 1: at once (the old behaviour)
    tl.classify(10 * S)
    assert tl.classify(0) == RESET


def test_candidates_that_do_not_follow_each_other_start_again():
    tl = _timeline()
    tl.classify(0)
    assert tl.classify(100 * S) == PENDING and tl.classify(200 * S) == PENDING      # 100 s apart: not a timeline
    assert len(tl.pending) == 1 and tl.strays == 1
    assert tl.classify(200 * S + MS2) == PENDING and tl.classify(200 * S + 2 * MS2) == RESET


def test_a_held_input_has_no_forward_limit():
    tl = StampTimeline(gap_ns=None, jump_ns=S, persist=3)      # the battery (a side input)
    tl.classify(0)
    assert tl.classify(60 * S) == ACCEPT


# ------------------------------------------------------------------ the front end of a real node
def _dob(**opts):
    from pifdi_estimators.nodes.dob_node import DobEstimator
    from pifdi_estimators.ros.parameters import edge_defaults
    from pifdi_estimators.schema import ESTIMATOR_SCHEMA
    est = DobEstimator(ESTIMATOR_SCHEMA.defaults(), {**edge_defaults(("imu", "cmd_wrench")), **opts},
                       logging.getLogger("test_input_safety"))
    steps = []
    est.emit = lambda name, m: steps.append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)
    return est, steps


def _feed(est, stream, ks, bad=None, imu=None):
    for k in ks:
        m = stream.msgs(k * bi.DT, (bad or {}).get(k))
        est.handler("imu")(imu(k, m["imu"]) if imu else m["imu"])
        est.handler("cmd")(m["cmd"])


def _status(est, topic):
    st = next(s for s in est.diagnostics(time.monotonic()) if s.name.endswith(f"input {topic}"))
    return st.level[0], st.message, {kv.key: kv.value for kv in st.values}


def test_a_rejected_sample_never_moves_the_clock():
    """A NaN Imu stamped with the wall clock: rejected, and the next real sample is in order.
    Before, its stamp was kept and the next sample "jumped back": the estimators reset."""
    est, steps = _dob()
    s = bi.Stream(1.0)
    _feed(est, s, range(10))
    est.handler("imu")(bi.stray_imu(time.time(), nan=True))
    _feed(est, s, range(10, 20))
    level, msg, kv = _status(est, "imu")
    assert est.front.resets == 0 and len(steps) == 20
    assert (kv["rejected_nonfinite"], kv["stray_stamps"]) == ("1", "0") and level == 1 and "NaN" in msg


def test_a_valid_stray_is_dropped_and_a_flood_is_named_with_its_count():
    est, steps = _dob()
    s = bi.Stream(1.0)
    _feed(est, s, range(5))
    for k in range(5, 105):                 # a valid wall-clock Imu after every sample
        _feed(est, s, [k])
        est.handler("imu")(bi.stray_imu(time.time(), nan=False))
    _feed(est, s, [105])
    level, msg, kv = _status(est, "imu")
    assert est.front.resets == 0 and len(steps) == 106
    assert kv["stray_stamps"] == "100" and level == 1 and "100 stray stamps dropped" in msg


def test_a_persistent_forward_gap_re_arms_without_losing_a_sample():
    est, steps = _dob()
    s = bi.Stream(2.0)
    _feed(est, s, list(range(500)) + list(range(1125, 1200)))      # 1.25 s of every input cut
    level, msg, kv = _status(est, "imu")
    assert est.front.resets == 1 and len(steps) == 575              # the five held samples fed after the reset
    assert est.front.last_reset == "stamps of 'imu' jumped forward by 1.252 s (0.998 -> 2.250 s, 5 samples on)"
    assert level == 1 and "stamps jumped forward by 1.252 s at 2.250 s: estimators re-armed" in msg


def test_a_second_of_every_input_cut_re_arms_the_chain_instead_of_a_false_alarm():
    """The rolling hover (2 rad/s) with [1.0, 2.25) s cut, through the three estimators: the
    DOB took the 1.25 s as one step and the chain declared "thrust fault on motor 1: 72.2 %
    (2.36 N) lost, declared at 2.258 s" before. Now it re-arms and declares the fault of 3.5 s."""
    first = next(s for s in bi.in_process("gap") if s[2])
    assert first[0] == pytest.approx(3.54) and first[5].startswith("thrust fault on motor 2")


def test_a_torque_of_1e308_is_rejected_with_its_reason_and_the_core_never_sees_it():
    est, steps = _dob()
    s = bi.Stream(1.0)
    _feed(est, s, range(100), bad={k: "huge_torque" for k in range(40, 45)})
    level, msg, kv = _status(est, "cmd_wrench")
    assert len(steps) == 95 and all(math.isfinite(x) for x in est.stage.dob.d_total.ravel())
    assert kv["rejected_implausible"] == "5"
    assert kv["last_rejection"] == "torque 1e+308 N m beyond input_limits.torque_n_m (1000 N m)" and level == 1


@pytest.mark.parametrize("mode, used, mismatches, rejected", [("warn", 100, "10", "0"), ("reject", 90, "0", "10"),
                                                               ("off", 100, "0", "0")])
def test_frame_check_warn_reject_or_off(mode, used, mismatches, rejected):
    est, steps = _dob(frame_check=mode)
    _feed(est, bi.Stream(1.0), range(100), bad={k: "frame" for k in range(40, 50)})
    _, msg, kv = _status(est, "imu")
    assert len(steps) == used and (kv["frame_mismatches"], kv["rejected_frame"]) == (mismatches, rejected)
    assert ("frame_id 'base_link' is not in body_frame_ids (base_link_frd)" in msg) == (mode != "off")


def test_configured_frame_names_are_accepted():
    est, steps = _dob(body_frame_ids=["base_link_frd", "base_link"], frame_check="reject")
    _feed(est, bi.Stream(1.0), range(50), bad={k: "frame" for k in range(10, 20)})
    assert len(steps) == 50


# ------------------------------------------------------------------ the isolator's latched fault
def _chain():
    """The three estimators wired as in the graph; the isolator's statuses in ``out``."""
    from pifdi_estimators.nodes.dob_node import DobEstimator
    from pifdi_estimators.nodes.fault_isolator_node import IsolatorEstimator
    from pifdi_estimators.nodes.wind_ekf_node import WindEstimator
    from pifdi_estimators.ros.parameters import edge_defaults
    from pifdi_estimators.schema import ESTIMATOR_SCHEMA
    p, o = ESTIMATOR_SCHEMA.defaults(), edge_defaults(("imu", "odom", "cmd_wrench", "motor_commands"))
    log = logging.getLogger("test_input_safety")
    wind, dob, iso = WindEstimator(p, o, log), DobEstimator(p, o, log), IsolatorEstimator(p, o, log)
    out = []
    wind.emit = lambda name, m: iso.handler("wind")(m) if name == "wind_moment" else None
    dob.emit = lambda name, m: iso.handler("dist")(m)
    iso.emit = lambda name, m: out.append(m) if name == "fault_status" else None

    def feed(stream, ks):
        for k in ks:
            m = stream.msgs(k * bi.DT)
            for key, est in (("imu", wind), ("imu", dob), ("odom", wind), ("cmd", wind), ("cmd", dob),
                             ("motors", iso)):
                est.handler(key)(m[key])
    return iso, out, feed


def test_no_data_from_start_up_then_a_fault_kept_through_silence_and_a_restart_until_cleared():
    iso, out, feed = _chain()
    (name, s), = iso.timer_messages(time.monotonic())                      # before any input
    assert name == "fault_status" and s.state == s.STATE_NO_DATA and not s.detected
    assert s.message == "no data: no input yet (disturbance, wind_moment, motor_commands)"
    feed(bi.Stream(1.0, fault_t_s=2.0), range(1500))
    declared = out[-1]
    assert declared.detected and declared.state == declared.STATE_FAULT and declared.faulty_motor > 0
    (_, s), = iso.timer_messages(time.monotonic() + 60.0)                   # every input silent
    assert (s.state, s.detected, s.faulty_motor, s.fault_kind, s.severity_n) == (
        s.STATE_NO_DATA, True, declared.faulty_motor, declared.fault_kind, declared.severity_n)
    assert s.message.startswith("no data: disturbance, wind_moment, motor_commands silent for > 2 s; fault kept: "
                                "thrust fault on motor")
    n = len(out)
    feed(bi.Stream(1.0), range(600))                                        # a restart at stamp 0, no fault
    assert iso.front.resets == 1
    after = out[n:]
    assert after and all(m.detected and m.state == m.STATE_FAULT and m.faulty_motor == declared.faulty_motor
                         and m.message.endswith("latched until ~/reset" if m.header.stamp.sec >= 1
                                                else "detector re-arming") for m in after)
    text = iso.clear_fault()
    assert text == f"fault cleared ({declared.message}); detector re-armed" and iso.front.resets == 2
    feed(bi.Stream(1.0), range(600, 1200))
    assert out[-1].state == out[-1].STATE_OK and not any(m.detected for m in out[-500:])
    assert iso.clear_fault() == "no fault declared; detector re-armed"
