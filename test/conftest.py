"""Shared test set-up: headless plotting, project paths, and the two test tiers."""
import os
import sys
import time
import warnings
from pathlib import Path

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
# One OpenBLAS thread per process (numpy's and scipy's), here and in every process the tests
# start (the variable is inherited), as the Monte Carlo workers run (montecarlo/runner.py):
# the suite's products are small batched ones, below OpenBLAS's threading threshold, so one
# thread computes the same numbers; but the threads it wakes for each small call wait for a
# core as soon as another process is busy (test_wind's 20000-vehicle Dryden set-up: 46 s with
# its threads, 1.5 s without, another process on both cores).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
REPO = Path(__file__).resolve().parents[1]
for sub in ("src/pifdi_estimators", "src/pifdi_sim"):
    p = str(REPO / sub)
    if p not in sys.path:
        sys.path.insert(0, p)
if "numpy" in sys.modules:      # loaded before this file (a plugin): the variable came too late
    from pifdi_sim.experiments.montecarlo.runner import _limit_blas_threads
    _limit_blas_threads(int(os.environ["OPENBLAS_NUM_THREADS"]))


# --- Test tiers ----------------------------------------------------------------------------
# The fast tier is everything not listed below: core and unit tests, in-process, no DDS
# traffic; a plain `pytest` runs it (pytest.ini: -m "not full"). The full tier is marked
# `full` here (not in the test files): tests that start ROS node processes over DDS, run
# Monte Carlo batches, replay bags, or take more than ~4 s on their own (one exception: the
# in-process Case 1 of test_case1.py, the core's acceptance test, stays fast: it runs in a
# process of its own beside the rest of the tier, see "Background Case 1 runs" below). Run
# the full tier with `pytest -m full`, both with `pytest -m ""` or scripts/test.sh (CI).
# Times: the test with its module fixtures, on the 2-core machine, others idle.
# A new slow test goes here, by module or by test function name (parameters left out).

FULL_MODULES = {
    "test_graph": "the node graph as processes over DDS (5-25 s a test)",
    "test_bad_input": "estimator node processes fed by a publisher process over DDS (~15-40 s a test), and a "
                      "Case 1 bag recorded, cut and replayed through the graph (~2 min)",
    "test_bag_replay": "records Case 1 through the graph into a bag and replays it (~90 s)",
    "test_report": "pifdi-report runs Case 1 and Monte Carlo batches of Case 2",
    "test_threshold_calibration": "pifdi-calibrate runs Case 1 and a Monte Carlo batch (~30 s)",
    "test_log_replay": "imports public logs, replays them in-process (one at 250 Hz) and one through the graph (~25 s)",
    "test_log_table": "scripts/log_table.py on three public failure logs: import, identify, replay (~30 s)",
    "test_log_vehicle": "pifdi-identify and pifdi-calibrate --bag on public logs (~30 s)",
    "test_reconfiguration_guard": "a lockstep graph run with an intruder process and a second orchestrator",
    "test_load": "real-time graph runs at 500 Hz with a complete failure, and one that loses messages",
    "test_fdi_process": "a lockstep graph run with the stages in one process, against the session's Case 1 bag",
    "test_fdi_chain": "the one-process chain against the three estimators on three configurations (~8 s)",
}

FULL_TESTS = {
    "test_case1": {
        "test_the_flapping_law_works_when_estimator_and_plant_match": "another Case 1 run, flapping law (~5 s)",
    },
    "test_montecarlo": {
        "test_same_seed_same_results_on_one_core_and_two": "Monte Carlo batches in 1 and 2 workers (~8 s)",
        "test_a_trial_alone_matches_the_same_trial_in_a_batch": "uses the same Monte Carlo batches",
        "test_an_invalid_parameter_in_a_worker_process_is_raised_not_hung":
            "a Monte Carlo batch in a worker pool (it once hung the pool)",
        "test_monte_carlo_isolation_accuracy_of_detected_faults_at_least_99_percent":
            "the full 300 + 300 trial Monte Carlo",
        "test_monte_carlo_zero_false_alarms_with_the_calibrated_threshold": "the full Monte Carlo",
        "test_monte_carlo_reports_detection_by_severity_band_and_beats_the_baseline": "the full Monte Carlo",
    },
    "test_fault_modes": {
        "test_fault_mode_is_detected_isolated_signed_and_sized": "a batch of six 8 s closed-loop trials (~7 s fixture)",
        "test_bias_monte_carlo_isolates_motor_and_sign_and_sizes_the_bias": "a Monte Carlo batch (~5 s)",
        "test_a_complete_failure_while_another_motor_is_saturated_is_still_declared": "slow simulation (~10 s)",
        "test_a_bias_on_a_lightly_loaded_motor_is_not_taken_for_a_complete_failure": "slow simulation (~8 s)",
    },
    "test_reconfiguration": {
        "test_complete_failure_is_reported_and_the_reconfigured_vehicle_holds_altitude":
            "closed-loop failure runs (~14 s fixture)",
        "test_without_reconfiguration_the_same_failures_do_worse": "the same closed-loop runs, and more",
        "test_weathervaning_holds_the_failures_that_yaw_last_loses": "closed-loop runs, flapping law (~17 s)",
        "test_drifting_with_the_wind_holds_every_failure_even_without_a_hover_trim":
            "closed-loop runs (~21 s)",
        "test_lead_compensated_test_reports_a_complete_failure_sooner_and_not_a_partial_loss":
            "closed-loop runs (~10 s)",
    },
    "test_realistic_detector": {
        "test_learning_on_the_noise_alone_keeps_a_loss_the_gust_widening_hides":
            "a 9.5 s simulated flight through two detector pipelines (~10 s)",
        "test_the_joint_preset_learns_a_c_moment_error_that_hides_a_step_from_the_whitened_one":
            "a simulated flight through two detector pipelines (~8 s)",
        "test_the_wind_moment_uncertainty_keeps_a_sharp_gust_on_an_unlearnt_law_from_declaring":
            "simulated flights through two detector pipelines (~7 s)",
    },
    "test_direction_test": {
        "test_the_steady_air_cusum_declares_a_six_percent_loss_the_first_one_misses":
            "a 6 s simulated flight through two detector pipelines (~7 s)",
    },
    "test_step_test": {
        "test_the_step_test_declares_a_small_loss_the_steady_preset_misses":
            "a 7 s simulated flight through two detector pipelines (~10 s)",
    },
    "test_lag_calibration": {
        "test_slow_rotors_in_a_simulated_flight_are_learnt_instead_of_declared":
            "a 6.5 s simulated flight through two detector pipelines (~8 s)",
    },
    "test_wind": {
        "test_stationary_covariance_is_exact_and_dt_independent": "long turbulence statistics (~20 s)",
    },
    "test_fast_replay": {
        "test_the_fast_path_equals_the_message_path_in_latest_pairing_and_with_battery":
            "two more configurations of the same bag, both paths (~6 s)",
        "test_the_case1_bag_replays_the_same_on_both_paths": "the session's Case 1 bag on both paths (~10 s)",
    },
    "test_msgs": {
        "test_pub_sub_across_processes": "publishes the messages from another process over DDS",
    },
    "test_live_tuning": {
        "test_a_lower_threshold_set_on_the_running_isolator_declares_at_the_fifth_sample_after_it":
            "a fault_isolator process fed over DDS, its parameters set through its service (6-14 s fixture)",
        "test_out_of_range_wrong_type_and_read_only_values_are_refused_with_the_reason": "the same fixture",
        "test_a_second_publisher_on_disturbance_is_named_on_diagnostics_with_its_count": "the same fixture",
        "test_sigterm_ends_the_isolator_cleanly": "the same fixture",
    },
    "test_writer_match": {
        "test_watch_waits_for_the_writers_own_match": "rclpy nodes matching over DDS, waits on discovery (~3 s)",
    },
    "test_namespace": {
        "test_the_graph_publishes_under_pifdi_and_nothing_global": "a recorded graph run in /pifdi and a second "
                                                                   "orchestrator on its domain (~35 s fixture)",
        "test_the_bag_keeps_the_names_without_the_namespace": "the same graph run",
        "test_a_second_graph_in_another_namespace_runs_beside_it": "the same graph run",
    },
}


# --- Shared fixtures ----------------------------------------------------------------------
#: simulated seconds of the shared Case 1 recording (the fault at 10 s, settled by 11.5 s)
CASE1_BAG_S = 11.5


@pytest.fixture(scope="session")
def case1_recorded(tmp_path_factory):
    """Case 1 (cut at CASE1_BAG_S) recorded through the node graph into an MCAP bag, once per
    session (test_bag_replay and test_bad_input share it; nobody may modify it):
    (bag directory, the run's --json results)."""
    import json
    import uuid
    import graph_helpers as gh
    d = tmp_path_factory.mktemp("case1_recorded")
    bag, js = d / "case1_bag", d / "live.json"
    p = gh.run_orchestrator("--duration", str(CASE1_BAG_S), "--no-figures", "--json", str(js), "--record",
                            str(bag), "-q", domain=gh.new_domain_id(), tag=uuid.uuid4().hex)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    return bag, json.loads(js.read_text())


# --- Background Case 1 runs ----------------------------------------------------------------
# A test module may define ``background_case1_args(item)``: the pifdi_sim.experiments.case1
# arguments of the in-process Case 1 run that test reads (or None). The runs of the selected
# tests (identical argument lists once) go to two processes of their own. In the fast tier
# (one pytest process, about one core) they start when the session begins and those tests
# run last (pytest_collection_modifyitems), so the runs overlap the rest of the tier instead
# of adding to it; with full-tier tests in the session they start when the first test asks.
# The test reads its run with the fixture ``background_case1`` (``background_case1(request)``:
# (the run's --json, its directory, which "{out}" in the arguments names)).

@pytest.fixture(scope="session", autouse=True)
def _background_case1_runs(request, tmp_path_factory):
    import json
    import subprocess
    jobs, job_of = [], {}                  # the distinct argument lists; a test's job index
    for item in request.session.items:
        fn = getattr(getattr(item, "module", None), "background_case1_args", None)
        args = fn(item) if fn else None
        if args is None:
            continue
        if list(args) not in jobs:
            jobs.append(list(args))
        job_of[item.nodeid] = jobs.index(list(args))
    if not jobs:
        yield None
        return
    d = tmp_path_factory.mktemp("case1_background")
    outs = [d / str(k) for k in range(len(jobs))]
    spec = [[[x.replace("{out}", str(o)) for x in a] + ["--quiet", "--json", str(o / "case1.json")], str(o / "rc")]
            for a, o in zip(jobs, outs)]
    for o in outs:
        o.mkdir()
    code = ("import json, os, sys\nfrom pifdi_sim.experiments import case1\n"
            "for args, rc_path in json.load(open(sys.argv[1])):\n"
            "    rc = case1.main(args)\n"
            "    open(rc_path + '.tmp', 'w').write(str(rc))\n"
            "    os.replace(rc_path + '.tmp', rc_path)\n")
    procs = []

    def start():
        """The jobs in two processes (the first, third, ... job in one, the others in the other)."""
        for w in range(min(2, len(spec))):
            (d / f"jobs{w}.json").write_text(json.dumps(spec[w::2]))
            with open(d / f"stderr{w}", "w") as err:
                procs.append(subprocess.Popen([sys.executable, "-c", code, str(d / f"jobs{w}.json")], cwd=REPO,
                                              stdout=subprocess.DEVNULL, stderr=err))
    # With full-tier tests in the session both cores are busy anyway: start when the first test
    # that reads a run asks for it; in the fast tier (one pytest process) at once.
    if not any(item.get_closest_marker("full") for item in request.session.items):
        start()

    def get(req):
        k = job_of[req.node.nodeid]
        if not procs:
            start()
        out, proc = outs[k], procs[k % 2]
        while not (out / "rc").exists() and proc.poll() is None:     # a process runs its jobs in order
            time.sleep(0.1)
        assert (out / "rc").exists() and (out / "rc").read_text() == "0", (d / f"stderr{k % 2}").read_text()[-3000:]
        return json.loads((out / "case1.json").read_text()), out
    yield get
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.fixture
def background_case1(_background_case1_runs):
    """``background_case1(request)``: (the --json results, the output directory) of the
    requesting test's background Case 1 run (its module's ``background_case1_args``)."""
    assert _background_case1_runs is not None, "no background_case1_args for this test"
    return _background_case1_runs


def _full_reason(item):
    module = item.path.stem
    return FULL_MODULES.get(module) or FULL_TESTS.get(module, {}).get(getattr(item, "originalname", item.name))


@pytest.hookimpl(tryfirst=True)      # before -m deselects by marker
def pytest_collection_modifyitems(config, items):
    seen = {}
    for item in items:
        seen.setdefault(item.path.stem, set()).add(getattr(item, "originalname", item.name))
        if _full_reason(item):
            item.add_marker(pytest.mark.full)
    # the tests that read a background Case 1 run go last (see _background_case1_runs)
    items.sort(key=lambda i: hasattr(getattr(i, "module", None), "background_case1_args"))
    # A renamed slow test would silently land in the fast tier: name the stale entries
    # (only when whole modules were collected, not single tests).
    if any("::" in a for a in config.args):
        return
    for module, tests in FULL_TESTS.items():
        if module in seen:
            for name in sorted(set(tests) - seen[module]):
                warnings.warn(pytest.PytestWarning(
                    f"test/conftest.py FULL_TESTS: no test {module}::{name} (renamed? its tier is lost)"))


@pytest.fixture(scope="module")
def af():
    """The default airframe (config/fdi.yaml's), for the detector component tests."""
    from pifdi_estimators.airframe import build_airframe
    from pifdi_estimators.params import default_param_files, load_params
    return build_airframe(load_params(default_param_files()))
