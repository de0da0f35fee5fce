"""Case 1 of the paper, in-process (the acceptance test of the core issue)."""

import numpy as np
import pytest




def background_case1_args(item):
    """The Case 1 run each test reads, run in the background (conftest._background_case1_runs):
    the paper's Case 1 with figures for the tests of ``result``, a shorter variant for the
    wind-law tests."""
    name = getattr(item, "originalname", item.name)
    if name == "test_the_flapping_law_works_when_estimator_and_plant_match":
        laws = item.callspec.params
        return ["--duration", "12", "--no-figures", "--set", f"truth.wind_moment_law={laws['truth_law']}",
                "--set", f"airframe.wind_moment_law={laws['est_law']}"]
    if name == "test_a_mismatched_wind_law_wrecks_the_residual":
        return ["--duration", "6", "--no-figures", "--set", "truth.wind_moment_law=paper_eq2",
                "--set", "airframe.wind_moment_law=flapping"]
    return ["--figures", "{out}/fig"]


@pytest.fixture
def result(background_case1, request):
    """(metrics, output directory) of the paper's Case 1, in-process (with its figures)."""
    return background_case1(request)


def test_no_alarm_before_the_fault(result):
    m, _ = result
    assert m["false_alarm"] is False
    assert m["detection_time_s"] >= 10.0
    assert m["p1_max_residual_n_m"] < m["threshold_n_m"]
    assert m["p2_max_residual_n_m"] < m["threshold_n_m"]


def test_detection_latency_beats_the_paper(result):
    m, _ = result
    assert 0.0 < m["latency_s"] <= 0.10          # paper: 0.18 s


def test_motor_1_isolated_and_severity_within_2_points(result):
    m, _ = result
    assert m["isolated_motor"] == 1
    assert int(np.argmax(m["scores_at_detection"])) == 0
    assert abs(m["severity_fraction"] - 0.20) <= 0.02
    assert m["severity_n"] > 0


def test_standard_dob_baseline_false_alarms_in_p2(result):
    m, _ = result
    assert m["baseline_false_alarm"] is True
    assert m["baseline_false_alarm_in_p2"] is True
    assert m["p2_raw_dob_max_n_m"] > 3 * m["threshold_n_m"]   # the gust alone, lumped with everything


def test_flight_stays_controlled(result):
    m, _ = result
    assert m["attitude_error_max_prefault_deg"] < 1.5
    assert m["altitude_loss_after_fault_m"] < 1.0
    assert m["recovery_s"] < 1.0
    assert m["max_position_error_m"] < 2.0        # position hold through the gust and the loss


def test_figures_are_written_as_png(result):
    m, out = result
    names = sorted(p.name for p in (out / "fig").glob("*.png"))
    assert names == ["fig3_decoupling.png", "fig4_flight.png", "fig5_trajectory.png"]
    for p in (out / "fig").glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 20_000


@pytest.mark.parametrize("truth_law, est_law", [("flapping", "flapping")])
def test_the_flapping_law_works_when_estimator_and_plant_match(truth_law, est_law, background_case1, request):
    """The notes: either law works if the estimator's law matches the plant's (Case 1 for 12 s,
    truth.wind_moment_law=truth_law, airframe.wind_moment_law=est_law: background_case1_args)."""
    m, _ = background_case1(request)
    assert m["false_alarm"] is False and m["isolated_motor"] == 1 and m["latency_s"] <= 0.10


def test_a_mismatched_wind_law_wrecks_the_residual(background_case1, request):
    """paper_eq2 plant, flapping estimator: residual of order sqrt(2) C_m |v_w| (> 1 N m) before the fault
    (Case 1 for 6 s: background_case1_args)."""
    m, _ = background_case1(request)
    assert m["p1_max_residual_n_m"] > 1.0
    assert np.isfinite(m["detection_time_s"]) and m["detection_time_s"] < 2.0   # alarm at once
