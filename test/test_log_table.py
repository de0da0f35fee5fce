"""scripts/log_table.py, the script behind docs/logs.md's tables, on public failure logs.

It runs the user's commands (pifdi-import, pifdi-identify, pifdi-replay) with nothing
written by hand. Here on two ArduPilot SITL logs (a loss; a gain, whose moment is a loss on
the mirror motor's) and one PX4 log (the whole folder takes about two minutes:
``scripts/log_table.py --out DIR --write-docs``): the fault is declared on the right motor
with the right kind, nothing before the injection, within 0.25 s of it at the log's IMU
rate, and the rows equal those docs/logs.md shows. And the real quadcopter's two good-propeller
flights, each replayed with the params, trim and threshold pifdi-identify wrote from the
other: no alarm. Skipped when ../shared/logs is absent; the script's refusal of a bad
``--params`` / ``--set`` is checked without them.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
LOGS = REPO.parent / "shared" / "logs"
ONLY = ("ardupilot_sitl/hexa-x_m1.bin", "ardupilot_sitl/hexa-x_m5.bin", "px4_rflymad/TestCase_3_1000000002.ulg")
# hexa-x_m5: the passthrough first drives motor 5 *up*, a gain whose moment is that of a loss
# on its mirror motor 2; the thrust deficit at the declaration tells them apart
KIND = {"ardupilot_sitl/hexa-x_m5.bin": "GAIN"}
GOOD = "ardupilot_real_quad/*good*"     # the real quad's good-propeller flights, each the other's reference


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    if not any(LOGS.glob(GOOD)):
        pytest.skip(f"public logs {LOGS / GOOD} not found (the logs live outside the repository in ../shared/logs)")
    for rel in ONLY:
        if not (LOGS / rel).exists():
            pytest.skip(f"public log {LOGS / rel} not found (the logs live outside the repository in ../shared/logs)")
    # one run of the script per log, side by side (each log's rows are its own: import,
    # identify and replay of that log alone); their rows and tables put together in ONLY's order
    out = tmp_path_factory.mktemp("logtable")
    procs = []
    for i, rel in enumerate((*ONLY, GOOD)):
        d = out / str(i)
        d.mkdir()
        o, e = open(d / "stdout", "w+"), open(d / "stderr", "w+")
        cmd = [sys.executable, str(REPO / "scripts" / "log_table.py"), "--out", str(d), "--json", str(d / "t.json"),
               "--only", rel]
        procs.append((subprocess.Popen(cmd, stdout=o, stderr=e, text=True), d, o, e))
    res, text = {"failures": [], "flights": []}, ""
    try:
        for p, d, o, e in procs:
            p.wait(timeout=600)
            o.seek(0)
            e.seek(0)
            stdout, stderr = o.read(), e.read()
            assert p.returncode == 0, stderr[-3000:]
            part = json.loads((d / "t.json").read_text())
            for k in res:
                res[k] += part[k]
            text += stdout
    finally:
        for p, _, o, e in procs:
            if p.poll() is None:
                p.kill()
            o.close()
            e.close()
    return res, text


def test_each_failure_is_declared_on_the_right_motor_in_time_without_false_alarm(table):
    res, _ = table
    assert len(res["failures"]) == len(ONLY)
    for r in res["failures"]:
        assert r["false_alarms"] == 0, r
        assert r["declared_motor"] == r["motor"] and r["motor_correct"] is True, r
        assert 0.0 < r["latency_s"] <= 0.25, r
        kind = KIND.get(r["log"], "LOSS")
        assert r["declared_kind"] == kind, r
        assert r["after_1"].startswith(f"motor {r['motor']} {kind}"), r


def test_a_good_flight_raises_no_alarm_with_another_good_flights_params(table):
    """Trim, threshold and observer from one good flight; the other flight of the same vehicle
    stays below it (the debounce spans the long observer the identification chose: rates.py)."""
    res, text = table
    flights = res["flights"]
    assert len(flights) == 2 and {f["reference"] for f in flights} == {f["flight"] for f in flights}, flights
    for f in flights:
        assert f["n_declarations"] == 0 and f["declared_s"] is None, f
        assert f["tau_s"] > 0.1, f                            # the vehicle is too noisy for the rate-matched observer
    doc = (REPO / "docs" / "logs.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith("| ") and "good" in line.split("|")[1]]
    assert len(rows) == 2
    for row in rows:
        assert row in doc, f"docs/logs.md is stale (run scripts/log_table.py --out DIR --write-docs): {row}"


def test_the_rate_follows_the_log(table):
    res, _ = table
    rates = {r["log"]: (r["imu_hz"], r["tau_s"]) for r in res["failures"]}
    assert rates[ONLY[0]][0] == pytest.approx(25.0, abs=0.5) and rates[ONLY[0]][1] >= 2 / 25.5
    assert rates[ONLY[-1]][0] == pytest.approx(250.0, abs=5) and rates[ONLY[-1]][1] == pytest.approx(0.02)


def test_docs_show_the_same_rows(table):
    _, text = table
    doc = (REPO / "docs" / "logs.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith("| ") and any(x in line for x in ONLY)]
    assert len(rows) == len(ONLY)
    for row in rows:
        assert row in doc, f"docs/logs.md is stale (run scripts/log_table.py --out DIR --write-docs): {row}"


@pytest.mark.parametrize("args, says", [
    (["--set", "detector.treshold_mode=fixed"], "did you mean 'detector.threshold_mode'"),
    (["--set", "detector.threshold_mode=fixd"], "must be one of fixed, airspeed_schedule"),
    (["--params", "no_such_file.yaml"], "no params file no_such_file.yaml"),
    (["--params", "config/presets/realistic_step.yaml", "--write-docs"], "--write-docs writes the identified"),
])
def test_a_bad_preset_option_is_refused_before_any_log_is_read(tmp_path, args, says):
    """--params / --set are checked against the schema first: one error line, exit 2, nothing
    imported (the output folder stays empty)."""
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, str(REPO / "scripts" / "log_table.py"), "--out", str(out),
                        "--logs", str(tmp_path), *args], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    assert says in p.stderr and p.stderr.startswith("log_table: error:"), p.stderr
    assert not out.exists() or not any(out.iterdir())


def test_a_preset_the_logs_rate_cannot_resolve_gives_a_refused_row(tmp_path):
    """The realistic preset at a 25 Hz log: its direction-test limits span fewer than five
    samples, so pifdi-replay refuses them and the row says so (the table is still made)."""
    rel = "ardupilot_sitl/hexa-x_m1.bin"
    if not (LOGS / rel).exists():
        pytest.skip(f"public log {LOGS / rel} not found (the logs live outside the repository in ../shared/logs)")
    p = subprocess.run([sys.executable, str(REPO / "scripts" / "log_table.py"), "--out", str(tmp_path / "o"),
                        "--only", rel, "--params", "config/presets/realistic_step.yaml", "--json",
                        str(tmp_path / "t.json")], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    row = json.loads((tmp_path / "t.json").read_text())["failures"][0]
    assert row["refused"] == "refused: direction_test.limit_s at 25.01 Hz" and row["declared_s"] is None, row
    assert "| refused: direction_test.limit_s at 25.01 Hz | - |" in p.stdout, p.stdout
