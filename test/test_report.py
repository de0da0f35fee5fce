"""``pifdi-report``: one command runs Case 1 and Case 2 (paper-faithful and robust preset on
the same trials, partial losses and thrust biases) and writes one Markdown report whose figures exist and \
whose numbers are
those of the JSON summaries written beside it."""
import json
import re
import subprocess

import pytest

from graph_helpers import BIN, REPO

N = 6     # faulty and fault-free trials: the report's content, not the paper's statistics
N_COMPLETE = 2     # closed-loop complete-failure trials per strategy and wind (--complete-trials)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    r = subprocess.run([str(BIN / "pifdi-report"), "--out", str(out), "--trials", str(N), "--fault-free", str(N),
                        "--complete-trials", str(N_COMPLETE), "--workers", "2", "--quiet"],
                       cwd=REPO, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    return out, (out / "report.md").read_text()


def test_report_has_every_section(report):
    _, md = report
    for heading in ("## Verdict", "## Case 1 (seed 1, in-process)", "## Case 2: Monte Carlo", "## Table 2",
                    "## Paper-faithful against the robust preset", "## Thrust bias", "## Complete failures"):
        assert heading in md, heading
    assert f"{N} faulty + {N} fault-free trials" in md


def test_report_figures_exist_as_png(report):
    out, md = report
    figs = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert {"fig3_decoupling.png", "fig6_residual_clusters.png", "confusion_matrix.png",
            "latency_vs_severity.png", "detection_vs_wind.png", "complete_failures_altitude.png"} <= set(figs)
    for f in figs:
        assert (out / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f


def test_report_numbers_are_the_runs_numbers(report):
    out, md = report
    c1 = json.loads((out / "case1.json").read_text())
    m2 = json.loads((out / "case2.json").read_text())
    mr = json.loads((out / "case2_robust.json").read_text())
    assert c1["isolated_motor"] == c1["true_motor"] == 1 and not c1["false_alarm"]
    assert f"detection time [s]                           | {c1['detection_time_s']:.3f}" in md
    assert m2["n_faulty"] == N and m2["n_fault_free"] == N
    a, r = m2["pifdi"], mr["pifdi"]
    row = f"| detection rate | {100 * a['detection_rate']:.1f} % | {100 * r['detection_rate']:.1f} % |"
    assert row in md
    assert (f"**False alarms: {a['false_alarms_fault_free']} in {N} fault-free trials and "
            f"{a['false_alarms_prefault']} in {N} pre-fault windows**") in md
    bias = json.loads((out / "case2_bias.json").read_text())
    assert bias["robust"]["n_faulty"] == N and bias["robust"]["n_fault_free"] == 0
    rb, pb = bias["robust"]["pifdi"], bias["paper_faithful"]["pifdi"]
    assert f"| detection rate | {100 * pb['detection_rate']:.1f} % | {100 * rb['detection_rate']:.1f} % |" in md
    cf = json.loads((out / "case2_complete.json").read_text())
    for key in ("weathervane", "drift", "weathervane_steady", "drift_steady"):
        c = cf[key]
        assert c["n"] == N_COMPLETE and 0 <= c["held_within_tolerance"] <= N_COMPLETE
        assert 0 <= c["detected"] <= N_COMPLETE
        wind = "steady 10 m/s" if key.endswith("_steady") else "10 m/s, turbulence, gust"
        assert (f"| `{key.removesuffix('_steady')}` | {wind} | {c['detected']} / {N_COMPLETE} | "
                f"{c['isolated_as_complete']} / {N_COMPLETE} | {c['held_within_tolerance']} / {N_COMPLETE} |") in md
    trials = (out / "case2_trials.csv").read_text().splitlines()
    assert len(trials) == 1 + 2 * N                                 # header + one row per trial
