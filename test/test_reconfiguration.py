"""Closing the loop: on a complete failure reported by the FDI, the controller drops the
motor (yaw given up first) and the vehicle holds altitude -- where the remaining motors
can hold it at all."""
import copy

import numpy as np
import pytest

from pifdi_estimators.airframe import build_airframe
from pifdi_sim.plant.control import ReducedAllocation
from pifdi_sim.experiments.montecarlo.runner import run_batches
from pifdi_sim.experiments.scenario import load_scenario
from pifdi_sim.plant.simulation import merged_params

MOTORS = (2, 3, 5)          # the failures the remaining five motors can hold in Case 1's wind (see below)
THR = 0.2327


def _summaries(*batches):
    """The per-trial summaries of each batch (params, trials, duration_s), the batches side by
    side on two worker processes (a trial's results do not depend on its batch: test_montecarlo)."""
    return run_batches([(p, trials, duration_s, THR) for p, trials, duration_s in batches], workers=2)


def _trials():
    base = load_scenario("case1").trial            # 10 m/s mean wind toward 45 deg, Dryden turbulence
    out = []
    for i, m in enumerate(MOTORS):
        t = copy.deepcopy(base)
        t.seed, t.gusts = 300 + i, []
        t.fault = {"mode": "complete_failure", "motor": m, "t_start_s": 6.0}
        out.append(t)
    return out


def _trim_wrench(af, speed=10.0, direction_deg=45.0):
    v = speed * np.array([np.cos(np.radians(direction_deg)), np.sin(np.radians(direction_deg)), 0.0])
    T = np.hypot(af.mass_kg * af.gravity_m_s2, af.c_drag_n_s_m * speed)
    return np.array([T, *(-af.c_moment_n_s * v)])        # thrust and the torque that cancels the wind moment


def test_which_failures_can_be_held_at_all_in_10_m_s_wind():
    """With thrust-to-weight 2 and C_moment 0.1 N s (1 N m of wind moment at 10 m/s), losing
    motor 4 in Case 1's wind leaves no thrust split that holds thrust, roll and pitch."""
    af = build_airframe(merged_params())
    ra, w = ReducedAllocation(af), _trim_wrench(af)
    short = {m: ra.shortfall(w, np.arange(6) == m - 1) for m in range(1, 7)}
    assert all(short[m] == pytest.approx(0.0, abs=1e-6) for m in MOTORS), short
    assert short[4] > 0.05, short


@pytest.fixture(scope="module")
def runs():
    cases = (False, True)
    return dict(zip(cases, _summaries(*[
        (merged_params(["config/presets/robust.yaml"], {"wind_ekf.backend": "vectorized",
                                                         "controller.reconfigure_on_failure": reconf}),
         _trials(), 14.0)                                          # 8 s after the failure
        for reconf in cases])))


def test_complete_failure_is_reported_and_the_reconfigured_vehicle_holds_altitude(runs):
    r = runs[True]
    assert np.all(r["det_t"] - 6.0 < 0.05)                       # detected within 50 ms
    assert r["det_motor"].tolist() == list(MOTORS)
    assert np.all(r["det_kind"] == 3)                            # reported as a complete failure
    assert np.all(r["sev_frac"] == 1.0)                        # held after the motor is dropped
    # in newtons: the motor's thrust when it was reported (hover 3.27 N), not its decayed model
    assert np.all((r["sev_n"] > 2.0) & (r["sev_n"] < 6.6)), r["sev_n"]
    assert np.all(r["reconfigured_t"] - 6.0 < 0.05)              # and the allocation switched (lead test)
    assert np.all(r["max_alt_dev_after_fault_m"] < 1.0), r["max_alt_dev_after_fault_m"]


def test_without_reconfiguration_the_same_failures_do_worse(runs):
    """The DOB-feedforward controller alone keeps commanding the dead motor: measured 10.5,
    0.63 and 2.26 m of altitude deviation in 8 s, against 0.06 m or less reconfigured."""
    r, rc = runs[False], runs[True]
    assert np.all(np.isnan(r["reconfigured_t"]))
    assert np.all(r["max_alt_dev_after_fault_m"] > 5 * rc["max_alt_dev_after_fault_m"])
    assert np.sum(r["max_alt_dev_after_fault_m"] > 1.0) >= 2



def _reachable_with_yaw_balanced(af, failed, thrust_n, torque_rp):
    """Smallest ||[T, tau_x, tau_y, tau_z = 0] error|| the motors left can reach in their limits."""
    from scipy.optimize import lsq_linear
    keep = ~failed
    target = np.array([thrust_n, torque_rp[0], torque_rp[1], 0.0])
    res = lsq_linear(af.allocation[:, keep], target, bounds=(af.f_min_n, af.f_max_n), method="bvls")
    return float(np.linalg.norm(af.allocation[:, keep] @ res.x - target))


def test_yaw_balanced_trim_lies_inside_a_one_sided_cone():
    """With one motor out of the Hexa-X, the torques the other five make with yaw balanced
    form a cone with its apex at zero: the trim point has the margin it was asked for in
    every direction, while the opposite torque cannot be made at all with yaw balanced."""
    af = build_airframe(merged_params())
    ra = ReducedAllocation(af)
    T = 1.05 * af.mass_kg * af.gravity_m_s2
    for m in range(6):
        failed = np.arange(6) == m
        c = ra.yaw_balanced_trim(failed, T, 0.4)
        assert 0.3 < np.linalg.norm(c) < 1.0, c
        for a in np.linspace(0, 2 * np.pi, 12, endpoint=False):
            u = np.array([np.cos(a), np.sin(a)])
            assert _reachable_with_yaw_balanced(af, failed, T, c + 0.39 * u) < 1e-6, (m + 1, a)
        assert _reachable_with_yaw_balanced(af, failed, T, -c) > 0.05, m + 1


@pytest.fixture(scope="module")
def flapping_runs():
    """Case 1's wind in the flapping world, motors 3, 4 and 5 out: the failures that
    holding the heading could not ride out there when the complete failure was reported
    ~80 ms after it (88, 53 and 28 m of altitude lost in 8 s). With the robust preset's
    lead-compensated test (reported ~20 ms after it) yaw_last holds 4 and 5 and still
    loses motor 3: measured 36.3, 0.06 and 0.46 m."""
    trials = _trials_for((3, 4, 5))
    cases = ("yaw_last", "weathervane")
    return dict(zip(cases, _summaries(*[
        (merged_params(["config/presets/flapping.yaml", "config/presets/robust.yaml"],
                       {"wind_ekf.backend": "vectorized", "controller.reconfigure_on_failure": True,
                        "controller.failure_strategy": strategy}),
         trials, 12.0)                                             # 6 s after the failure
        for strategy in cases])))


def _trials_for(motors):
    base = load_scenario("case1").trial
    out = []
    for m in motors:
        t = copy.deepcopy(base)
        t.seed, t.gusts = 299 + m, []
        t.fault = {"mode": "complete_failure", "motor": m, "t_start_s": 6.0}
        out.append(t)
    return out


def test_weathervaning_holds_the_failures_that_yaw_last_loses(flapping_runs):
    """Turning the heading until the wind moment is one the five motors balance with yaw
    held keeps the altitude within 1 m; giving up yaw alone lets the vehicle spin up and fall."""
    wv, yl = flapping_runs["weathervane"], flapping_runs["yaw_last"]
    assert wv["det_motor"].tolist() == [3, 4, 5] and np.all(wv["det_kind"] == 3)
    assert np.all(wv["max_alt_dev_after_fault_m"] < 1.0), wv["max_alt_dev_after_fault_m"]
    assert yl["max_alt_dev_after_fault_m"][0] > 5.0, yl["max_alt_dev_after_fault_m"]


def test_drifting_with_the_wind_holds_every_failure_even_without_a_hover_trim():
    """``failure_strategy: drift`` gives up the position first (level, the drag carries the
    vehicle with the wind): in Case 1's 10 m/s wind (paper's law) every motor's complete
    failure stays within 1 m of altitude, motor 4 included, for which no thrust split holds
    the hover point (test above); holding the position there loses more than 1 m.
    Measured: drift 0.06, 0.04, 0.06, 0.22, 0.04, 0.05 m; weathervane 1.09 (motor 1) and
    3.76 m (motor 4)."""
    trials = _trials_for(range(1, 7))
    w, d = _summaries(*[
        (merged_params(["config/presets/robust.yaml"],
                       {"wind_ekf.backend": "vectorized", "controller.reconfigure_on_failure": True,
                        "controller.failure_strategy": strategy}),
         trials, 14.0)                                             # 8 s after the failure
        for strategy in ("weathervane", "drift")])
    assert d["det_motor"].tolist() == [1, 2, 3, 4, 5, 6] and np.all(d["det_kind"] == 3)
    assert np.all(d["max_alt_dev_after_fault_m"] < 1.0), d["max_alt_dev_after_fault_m"]
    assert w["max_alt_dev_after_fault_m"][3] > 1.0, w["max_alt_dev_after_fault_m"]


def test_lead_compensated_test_reports_a_complete_failure_sooner_and_not_a_partial_loss():
    """``isolation.complete_failure_lead`` (robust preset): the fraction of eq. 7 lags a
    complete failure through the DOB and the smoothing and reaches 0.9 ~80 ms after it;
    on r + (tau_dob + tau_smooth) dr/dt it does ~20 ms after it. A 40 % loss, the largest
    partial loss of the Monte Carlo, is still reported as a partial loss and not dropped
    from the allocation. Measured in Case 1's wind: the allocation switched 0.018-0.020 s
    after the failure with the test, 0.100-0.178 s without."""
    trials = _trials() + [copy.deepcopy(t) for t in _trials()]
    for t in trials[3:]:
        t.fault = {"mode": "partial_loss", "motor": t.fault["motor"], "fraction": 0.4, "t_start_s": 6.0}
    off, on = _summaries(*[
        (merged_params(["config/presets/robust.yaml"],
                       {"wind_ekf.backend": "vectorized", "controller.reconfigure_on_failure": True,
                        "isolation.complete_failure_lead": lead}),
         trials, 7.5)
        for lead in (False, True)])
    for r in (on, off):
        assert r["det_motor"].tolist() == list(MOTORS) * 2
        assert r["det_kind"].tolist() == [3, 3, 3, 1, 1, 1], r["det_kind"]
        assert np.all(np.isnan(r["reconfigured_t"][3:]))          # the 40 % losses keep their motor
    assert np.all(on["reconfigured_t"][:3] - 6.0 < 0.04), on["reconfigured_t"]
    assert np.all(off["reconfigured_t"][:3] - 6.0 > 0.06), off["reconfigured_t"]
    assert np.all(on["max_alt_dev_after_fault_m"][:3] <= off["max_alt_dev_after_fault_m"][:3] + 0.01)


@pytest.mark.parametrize("strategy", ["drift", "weathervane"])
def test_drift_holds_the_vertical_force_at_the_tilt_the_vehicle_has(strategy):
    """With a motor dropped, ``drift`` (horizontal given up) asks for the thrust whose
    vertical part is the weight, m g / cos(tilt); the other strategies keep the geometric
    controller's projection of the wanted force on the body axis, m g cos(tilt). The tilt
    is capped at ``tilt_max`` (40 deg): at 60 deg drift asks m g / cos(40 deg)."""
    from pifdi_estimators.frames import euler_to_quat
    from pifdi_sim.plant.control import ControllerGains, FlightController
    p = merged_params([], {"controller.reconfigure_on_failure": True, "controller.failure_strategy": strategy})
    af = build_airframe(p)
    tilt = np.radians([20.0, 60.0])
    fc = FlightController(af, ControllerGains.from_params(p), batch_size=2)
    fc.set_failed_motors(np.tile(np.arange(6) == 0, (2, 1)))
    p_ref = np.tile([0.0, 0.0, -10.0], (2, 1))
    q = euler_to_quat(tilt, np.zeros(2), np.zeros(2))
    _, wrench = fc.update(0.002, p_ref, np.zeros(2), p_ref.copy(), np.zeros((2, 3)), q, np.zeros((2, 3)))
    mg = af.mass_kg * af.gravity_m_s2
    if strategy == "drift":
        expected = mg / np.cos(np.minimum(tilt, np.radians(40.0)))
    else:
        expected = mg * np.cos(tilt)
    assert wrench[:, 0] == pytest.approx(expected, rel=1e-6)
