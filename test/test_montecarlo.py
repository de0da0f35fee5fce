"""Monte Carlo engine: reproducibility across core counts, batch = single-vehicle path,
and the paper's statistical claims on the full 300 + 300 trials."""
import copy

import numpy as np
import pytest

from pifdi_sim.experiments.montecarlo.draw import McScenario, make_trials
from pifdi_sim.experiments.montecarlo.metrics import mc_metrics
from pifdi_sim.experiments.montecarlo.runner import balanced_chunk_size, run_batches, run_case2, run_trials
from pifdi_sim.experiments.scenario import Scenario
from pifdi_sim.plant.simulation import merged_params, run_in_process


SMALL_THR = 0.25


@pytest.fixture(scope="module")
def params():
    return merged_params()


@pytest.fixture(scope="module")
def short_mc():
    """case2 cut to 5 s trials with the fault at 2.5-3.5 s (enough for detection + settling)."""
    sc = McScenario.load("case2")
    sc = copy.deepcopy(sc)
    sc.duration_s = 5.0
    sc.ranges["fault_time_s"] = [2.5, 3.5]
    sc.ranges["fault_fraction"] = [0.25, 0.40]
    sc.ranges["gust_peak_s"] = [1.5, 4.5]
    return sc


@pytest.fixture(scope="module")
def small_runs(params, short_mc):
    trials = make_trials(short_mc, short_mc.seed, 6, True, 6)
    # a lower threshold than the calibrated one: these tests are about reproducibility, and
    # more detections make the comparison cover more of the diagnosis. The one-core run goes
    # on in this process while the two workers run (run_trials is run_batches of one batch)
    one = []
    two, = run_batches([(params, trials, short_mc.duration_s, SMALL_THR)], workers=2, chunk_size=3,
                       meanwhile=lambda: one.append(run_trials(params, trials, short_mc.duration_s, SMALL_THR,
                                                               workers=1, chunk_size=3)))
    return trials, one[0], two


def test_trials_are_drawn_from_their_own_streams(short_mc):
    a = make_trials(short_mc, 5, 10, True, 6)
    b = make_trials(short_mc, 5, 4, True, 6, start=6)          # trials 6..9 drawn on their own
    assert [t.seed for t in a[6:]] == [t.seed for t in b]
    assert [t.fault for t in a[6:]] == [t.fault for t in b]
    assert len({t.seed for t in a}) == 10
    free = make_trials(short_mc, 5, 10, False, 6)
    assert not {t.seed for t in a} & {t.seed for t in free}
    assert all(t.fault["mode"] == "none" for t in free)
    assert all(0.25 <= t.fault["fraction"] <= 0.40 for t in a)


def test_the_trials_are_cut_into_an_even_number_of_equal_chunks_whatever_the_workers():
    assert balanced_chunk_size(600, 400) == 300           # 2 chunks
    assert balanced_chunk_size(1300, 400) == 325          # 4 x 325, not 400, 400, 400, 100
    assert balanced_chunk_size(900, 400) == 225           # 4, not 3: two workers busy to the end
    assert balanced_chunk_size(1300, 150) == 130          # 10 x 130
    assert balanced_chunk_size(6, 6) == 3                 # at least two chunks
    assert balanced_chunk_size(1, 400) == 1
    assert balanced_chunk_size(0, 400) == 1


def test_same_seed_same_results_on_one_core_and_two(small_runs):
    _, one, two = small_runs
    assert one.keys() == two.keys()
    for k in one:
        np.testing.assert_array_equal(one[k], two[k], err_msg=k)
    assert np.isfinite(one["det_t"]).sum() >= 4          # the comparison covers real detections


def test_a_trial_alone_matches_the_same_trial_in_a_batch(params, short_mc, small_runs):
    trials, one, _ = small_runs
    i = int(np.nanargmin(np.where(np.isfinite(one["det_t"]), one["det_t"], np.nan)))   # a detected trial
    sc = Scenario("alone", short_mc.duration_s, trials[i].seed, trials[i], {})
    data = run_in_process(params, sc, threshold_n_m=SMALL_THR)   # filterpy EKF, B = 1
    assert data["detection_time_s"][0] == pytest.approx(one["det_t"][i], abs=1e-9)
    assert data["detected_motor"][0] == one["det_motor"][i]
    k = int(np.searchsorted(data["t_s"], one["det_t"][i] + 1.06 - 1e-9))
    assert data["severity_fraction"][k, 0] == pytest.approx(one["sev_frac"][i], abs=1e-6)


@pytest.fixture(scope="module")
def full_mc(params):
    sc = McScenario.load("case2")
    assert sc.n_trials == 300 and sc.fault_free_trials == 300
    faulty, free = run_case2(params, sc, n_faulty=300, n_free=300, seed=sc.seed, threshold=sc.threshold_n_m,
                             workers=None)
    return sc, faulty, free, mc_metrics(faulty, free, sc, 6, sc.threshold_n_m)


def test_monte_carlo_isolation_accuracy_of_detected_faults_at_least_99_percent(full_mc):
    _, _, _, m = full_mc
    assert m["pifdi"]["isolation_accuracy_detected"] >= 0.99
    # the accuracy is measured on many detections, not a handful (66 of 300 at the time of writing)
    assert m["pifdi"]["detection_rate"] * m["n_faulty"] >= 50


def test_monte_carlo_zero_false_alarms_with_the_calibrated_threshold(full_mc):
    sc, _, free, m = full_mc
    assert sc.seed != sc.calibration_seed
    assert m["pifdi"]["false_alarms_fault_free"] == 0
    assert m["pifdi"]["false_alarms_prefault"] == 0
    assert np.all(free["max_prefault_res"] < sc.threshold_n_m)


def test_monte_carlo_reports_detection_by_severity_band_and_beats_the_baseline(full_mc):
    _, _, _, m = full_mc
    rates = m["pifdi"]["detection_rate_by_severity"]
    assert len(rates) == 4 and all(r is not None for r in rates)
    assert rates[-1] >= rates[0]                       # larger losses are easier
    assert m["standard_dob"]["false_alarms_fault_free"] > m["pifdi"]["false_alarms_fault_free"]


def test_blas_thread_limit_is_restored():
    from pifdi_sim.experiments.montecarlo.runner import _SingleThreadedBlas, _openblas_thread_controls
    controls = _openblas_thread_controls()
    before = [get() for _, get in controls]
    try:
        for set_fn, _ in controls:      # the suite runs on one BLAS thread (conftest): two, to see the change
            set_fn(2)
        with _SingleThreadedBlas():
            assert all(get() == 1 for _, get in controls)
        assert all(get() == 2 for _, get in controls)
    finally:
        for (set_fn, _), n in zip(controls, before):
            set_fn(n)


def test_an_invalid_parameter_in_a_worker_process_is_raised_not_hung(params, short_mc):
    """A worker process sends its exception back to the parent through pickle: an
    invalid parameter (found only when a worker builds its simulation) is raised as the
    ParameterError, with its message, instead of leaving the pool waiting forever."""
    import pickle
    from pifdi_estimators.params import ParameterError
    e = pickle.loads(pickle.dumps(ParameterError("controller.failure_strategy", "bad")))
    assert (e.name, e.reason, str(e)) == ("controller.failure_strategy", "bad",
                                          "parameter 'controller.failure_strategy': bad")
    bad = dict(params, **{"controller.failure_strategy": "tumble"})
    trials = make_trials(short_mc, 2, 2, True, 6)
    with pytest.raises(ParameterError, match="controller.failure_strategy"):
        run_trials(bad, trials, 1.0, 0.3, workers=2, chunk_size=1)


def test_steady_wind_variant_draws_the_same_trials_without_turbulence_or_gust():
    """case2_complete_steady makes every draw of case2_complete (motor, failure time, wind
    direction), and a W20 of 0 and a 0 m/s gust leave the turbulence and the gust out."""
    gusty, steady = McScenario.load("case2_complete"), McScenario.load("case2_complete_steady")
    a, b = make_trials(gusty, 5, 20, True, 6), make_trials(steady, 5, 20, True, 6)
    assert [t.fault for t in a] == [t.fault for t in b]
    assert [t.mean_dir_rad for t in a] == [t.mean_dir_rad for t in b]
    assert all(t.turbulence and len(t.gusts) == 1 for t in a)
    assert all(not t.turbulence and t.gusts == [] and t.mean_speed_m_s == 10.0 for t in b)


def test_closed_loop_metrics_count_the_trials_held_within_the_tolerance():
    from pifdi_sim.experiments.montecarlo.metrics import closed_loop_metrics
    nan = np.nan
    faulty = {"reconfigured_t": np.array([5.02, nan, 6.03]), "fault_t": np.array([5.0, 5.5, 6.0]),
              "det_t": np.array([5.01, 5.6, 6.01]), "det_motor": np.array([2, 3, 4]),
              "fault_motor": np.array([2, 3, 1]), "det_kind": np.array([3, 1, 3]),
              "max_alt_dev_after_fault_m": np.array([0.2, 3.0, 1.0])}
    c = closed_loop_metrics(faulty, tolerance_m=1.0)
    assert (c["n"], c["detected"], c["isolated_as_complete"], c["reconfigured"], c["held_within_tolerance"]) \
        == (3, 3, 1, 2, 2)
    assert c["reconfiguration_latency_s"]["max"] == pytest.approx(0.03)
    assert c["altitude_dev_max_m"] == 3.0
    faulty["reconfigured_t"][:] = nan
    assert closed_loop_metrics(faulty) is None            # loop not closed: no closed-loop section
