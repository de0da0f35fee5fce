"""pifdi-calibrate: the threshold from fault-free runs, written as a params file."""
import json
import subprocess
import sys
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]


def _calibrate(*args, tmp):
    out = tmp / "cal.json"
    r = subprocess.run([sys.executable, "-m", "pifdi_sim.experiments.threshold_calibration", *args,
                        "--json", str(out), "--quiet"], capture_output=True, text=True, cwd=REPO, timeout=600)
    return r, (json.loads(out.read_text()) if out.exists() else None)


def test_case1_threshold_is_margin_times_the_largest_fault_free_residual_and_written_as_a_params_file(tmp_path):
    preset = tmp_path / "thr.yaml"
    r, res = _calibrate("--seeds", "1000", "--write-preset", str(preset), tmp=tmp_path)
    assert r.returncode == 0, r.stderr
    assert abs(res["threshold_n_m"] - 1.25 * res["max_residual_n_m"]) < 1e-12 and res["max_residual_n_m"] > 0
    written = yaml.safe_load(preset.read_text())["/**"]["ros__parameters"]["detector"]["threshold_n_m"]
    assert abs(written - res["threshold_n_m"]) < 1e-4
    r2, _ = _calibrate("--seeds", "1000", "--write", tmp=tmp_path)
    assert r2.returncode == 2 and "generated from the parameter schema" in r2.stderr


def test_monte_carlo_schedule_is_non_decreasing_and_reports_the_blocked_samples(tmp_path):
    r, res = _calibrate("--scenario", "case2", "--params", "config/presets/robust.yaml", "--trials", "4",
                        "--workers", "1", tmp=tmp_path)
    assert r.returncode == 0, r.stderr
    thr = res["schedule"]["threshold_n_m"]
    assert len(thr) >= 1 and all(b >= a for a, b in zip(thr, thr[1:]))
    assert len(res["max_blocked_statistic_per_bin_n_m"]) == len(thr)
