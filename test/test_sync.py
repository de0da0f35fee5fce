"""Input pairing of the estimator nodes: exact stamps, and latest values for autopilot topics."""
from pifdi_estimators.ros.sync import StampSync


def _collect():
    got = []
    return got, (lambda ns, slot: got.append((ns, dict(slot))))


def test_exact_pairing_waits_for_every_input_and_drops_stale_sets():
    got, cb = _collect()
    s = StampSync(("imu", "odom", "cmd"), cb)
    s.add("imu", 10, "i10")
    s.add("odom", 10, "o10")
    assert got == []
    s.add("imu", 20, "i20")
    s.add("odom", 20, "o20")
    s.add("cmd", 20, "c20")                 # set 20 completes; incomplete set 10 is dropped
    assert got == [(20, {"imu": "i20", "odom": "o20", "cmd": "c20"})] and s.dropped == 1
    s.add("cmd", 10, "c10")                 # older than the last completed set
    assert s.dropped == 2 and len(got) == 1


def test_latest_pairing_holds_odometry_and_commands_within_the_max_age():
    got, cb = _collect()
    s = StampSync(("imu", "odom", "cmd"), cb, mode="latest", max_age_ns=5)
    s.add("imu", 100, "i100")               # nothing held yet: dropped
    assert got == [] and s.dropped == 1
    s.add("odom", 98, "o98")
    s.add("cmd", 103, "c103")
    s.add("imu", 101, "i101")
    assert got == [(101, {"imu": "i101", "odom": "o98", "cmd": "c103"})]
    s.add("imu", 110, "i110")               # odom 98 is now 12 away: too old
    assert len(got) == 1 and s.dropped == 2
