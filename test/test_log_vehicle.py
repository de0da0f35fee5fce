"""pifdi-identify and pifdi-calibrate --bag on the public logs (skipped when ../shared/logs is absent).

What the logs' sources say about the vehicles is checked against what is identified:
ArduPilot SITL's copter has no wind moment and no wind (SIM_WIND_SPD 0), and its drag was
hand-fitted at 1.40 N s/m for the 3 kg default mass; a fault-free flight calibrates a
threshold under which that flight raises no alarm.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
LOGS = REPO.parent / "shared" / "logs"
BIN = Path(sys.executable).parent


def need(rel: str) -> Path:
    p = LOGS / rel
    if not p.exists():
        pytest.skip(f"public log {p} not found (the logs live outside the repository in ../shared/logs)")
    return p


def cmd(*args) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / args[0]), *map(str, args[1:])], capture_output=True, text=True, timeout=600)


def _hexa(out):
    bag = out / "hexa1"
    assert cmd("pifdi-import", need("ardupilot_sitl/hexa-x_m1.bin"), "-o", bag).returncode == 0
    p = cmd("pifdi-identify", bag, "--write", out / "id.yaml", "--json", out / "id.json")
    assert p.returncode == 0, p.stderr
    return bag, out / "id.yaml", json.loads((out / "id.json").read_text()), p.stdout


def _calibrated(tmp_path):
    """A fault-free real-quad flight imported, identified, calibrated and replayed:
    (calibrate's process, its JSON, the preset's text, replay's process, the replay's log report)."""
    bag = tmp_path / "good"
    assert cmd("pifdi-import", need("ardupilot_real_quad/straight_good_1.bin"), "-o", bag).returncode == 0
    ident = tmp_path / "id.yaml"
    assert cmd("pifdi-identify", bag, "--write", ident, "--no-threshold", "--observer", "keep").returncode == 0
    preset = tmp_path / "thr.yaml"
    p = cmd("pifdi-calibrate", "--bag", bag, "--params", ident, "--write-preset", preset, "--json", tmp_path / "c.json")
    if p.returncode != 0:
        return p, None, None, None, None
    r = cmd("pifdi-replay", bag, "--in-process", "--params", ident, "--params", preset, "--json", tmp_path / "r.json")
    rep = json.loads((tmp_path / "r.json").read_text())["log_report"] if r.returncode == 0 else None
    return p, json.loads((tmp_path / "c.json").read_text()), preset.read_text(), r, rep


@pytest.fixture(scope="module")
def chains(request, tmp_path_factory):
    """``chains(name)``: the hexa fixture's and the calibration test's command chains, those
    of the selected tests started side by side (each its own processes, one after the other)."""
    from concurrent.futures import ThreadPoolExecutor
    selected = {getattr(i, "originalname", i.name) for i in request.session.items
                if getattr(i, "module", None) is request.module}
    wanted = {"calibrated": _calibrated} if "test_calibrate_bag_sets_a_threshold_the_flight_stays_under" in selected \
        else {}
    if selected - {"test_calibrate_bag_sets_a_threshold_the_flight_stays_under"}:
        wanted["hexa"] = _hexa
    ex = ThreadPoolExecutor(2)
    futures = {k: ex.submit(fn, tmp_path_factory.mktemp(k)) for k, fn in wanted.items()}
    yield lambda name: futures[name].result()
    ex.shutdown(wait=True)


@pytest.fixture(scope="module")
def hexa(chains):
    return chains("hexa")


def test_identify_stops_before_the_injection_and_fits_the_sitl_copter(hexa):
    _, _, ident, text = hexa
    assert ident["segment_s"][1] < 79.847 - 0.9          # the passthrough at 79.847 s, minus 1 s
    assert "before the first fault injection" in text
    est = {e["name"]: e for e in ident["estimates"]}
    drag = est["airframe.c_drag_n_s_m"]
    assert drag["used"] and 1.2 < drag["value"] < 1.6 and drag["ci95"] < 0.1
    used_c = [e for n, e in est.items() if n.startswith("airframe.c_moment_n_s") and e["used"]]
    assert used_c and all(abs(e["value"]) <= max(e["ci95"], 0.005) for e in used_c)   # SITL: no wind moment
    kept = [e for n, e in est.items() if n.startswith("airframe.c_moment_n_s") and not e["used"]]
    assert all("the given value is kept" in e["note"] for e in kept)
    assert "mean wind over the segment 0.1" in text or "mean wind over the segment 0.0" in text


def test_identified_file_validates_and_carries_observer_trim_threshold(hexa):
    _, params, ident, _ = hexa
    p = cmd("pifdi-params", "--validate", params)
    assert p.returncode == 0, p.stdout + p.stderr
    for k in ("dob.tau_s", "trim.moment_n_m", "detector.threshold_n_m", "airframe.thrust_to_weight"):
        assert k in ident["params"]
    assert ident["params"]["dob.tau_s"] >= 2 / 25.5            # at least two samples of the 25 Hz IMU


def test_identify_refuses_a_bad_segment_in_one_line(hexa):
    bag = hexa[0]
    p = cmd("pifdi-identify", bag, "--segment", "90:80")
    assert p.returncode == 2 and p.stderr.strip().count("\n") == 0 and "--segment" in p.stderr
    p = cmd("pifdi-identify", bag, "--segment", "0:1")
    assert p.returncode == 2 and "samples in flight" in p.stderr


def test_calibrate_bag_sets_a_threshold_the_flight_stays_under(chains):
    p, res, preset_text, r, rep = chains("calibrated")
    assert p.returncode == 0, p.stderr
    assert res["threshold_n_m"] == pytest.approx(1.25 * res["per_bag"][0]["max_n_m"])
    assert "threshold_n_m" in preset_text
    assert r.returncode == 0, r.stderr
    assert rep["declaration"] is None, rep["declaration"]
