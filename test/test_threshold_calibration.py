"""pifdi-calibrate: the threshold from fault-free runs, written as a params file."""
import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]


def _cmd(*args, out):
    return [sys.executable, "-m", "pifdi_sim.experiments.threshold_calibration", *map(str, args), "--json", str(out),
            "--quiet"]


def _calibrate(*args, tmp):
    out = tmp / "cal.json"
    r = subprocess.run(_cmd(*args, out=out), capture_output=True, text=True, cwd=REPO, timeout=600)
    return r, (json.loads(out.read_text()) if out.exists() else None)


@pytest.fixture(scope="module")
def calibrations(tmp_path_factory):
    """The two calibrations of the tests below, started together (two processes side by side,
    each on one core): {name: (returncode, stderr, its JSON or None, its directory)}."""
    d = tmp_path_factory.mktemp("calibrations")
    runs = {"case1": ("--seeds", "1000", "--write-preset", d / "thr.yaml"),
            "case2": ("--scenario", "case2", "--params", "config/presets/robust.yaml", "--trials", "4",
                      "--workers", "1")}
    procs = {}
    for k, a in runs.items():
        with open(d / f"{k}.out", "w") as o, open(d / f"{k}.err", "w") as e:
            procs[k] = subprocess.Popen(_cmd(*a, out=d / f"{k}.json"), cwd=REPO, stdout=o, stderr=e)
    out = {}
    try:
        for k, p in procs.items():
            p.wait(timeout=600)
            js = d / f"{k}.json"
            res = json.loads(js.read_text()) if js.exists() else None
            out[k] = (p.returncode, (d / f"{k}.err").read_text(), res, d)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
    return out


def test_case1_threshold_is_margin_times_the_largest_fault_free_residual_and_written_as_a_params_file(
        calibrations, tmp_path):
    rc, err, res, d = calibrations["case1"]
    assert rc == 0, err
    assert abs(res["threshold_n_m"] - 1.25 * res["max_residual_n_m"]) < 1e-12 and res["max_residual_n_m"] > 0
    written = yaml.safe_load((d / "thr.yaml").read_text())["/**"]["ros__parameters"]["detector"]["threshold_n_m"]
    assert abs(written - res["threshold_n_m"]) < 1e-4
    r2, _ = _calibrate("--seeds", "1000", "--write", tmp=tmp_path)
    assert r2.returncode == 2 and "generated from the parameter schema" in r2.stderr


def test_monte_carlo_schedule_is_non_decreasing_and_reports_the_blocked_samples(calibrations):
    rc, err, res, _ = calibrations["case2"]
    assert rc == 0, err
    thr = res["schedule"]["threshold_n_m"]
    assert len(thr) >= 1 and all(b >= a for a, b in zip(thr, thr[1:]))
    assert len(res["max_blocked_statistic_per_bin_n_m"]) == len(thr)
