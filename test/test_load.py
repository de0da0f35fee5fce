"""Load (issue 17): real-time pacing with real node processes.

* 500 Hz at 1x real time with the Python plant and a complete failure of motor 2 at 2.5 s
  (``controller.reconfigure_on_failure``): the simulator is behind schedule much of the
  run on 2 cores, and still dispatches its subscriptions between samples: fault_status
  messages are handled while behind schedule (counted), and the complete failure
  reconfigures the allocation. Before: no callback while behind, so none was handled
  behind schedule and the status waited until the run caught up (8.9 s of wall time on a
  busy machine). The simulated time from the status' stamp to the reconfiguration is
  printed, not asserted: it adds the estimator chain's own lag, which is the machine's
  load (12 ms here with the chain keeping up; 126-222 ms measured when it lagged and lost
  statuses). A run that kept real time throughout is skipped, as not exercising the path.
* A run that must lose messages (precomputed samples published at 4x real time, 2000
  samples/s): exit 3 naming the counts, with ``--max-loss`` 0 (the default), counted the
  same way by the simulator and the orchestrator (:class:`pifdi_sim.graph.losses.
  LossCounts`). Before: exit 0 with a warning.
"""
from __future__ import annotations

import re
import sys
import uuid
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import graph_helpers as gh  # noqa: E402
from test_reconfiguration_guard import FAULT_S, short_failure_scenario  # noqa: E402

LOSS_LINE = r"(/fault_status) (\d+) of (\d+) \((\d+\.\d) %\)"


@pytest.fixture(scope="module")
def realtime_failure(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("load")
    return gh.run_orchestrator("--scenario", str(short_failure_scenario(tmp / "cf.yaml")), "--pacing", "realtime",
                               "--params", "config/presets/robust.yaml", "--set",
                               "controller.reconfigure_on_failure=true", "--no-figures", "-q",
                               domain=gh.new_domain_id(), tag=uuid.uuid4().hex)


def test_behind_schedule_the_simulator_still_handles_the_statuses(realtime_failure):
    err = realtime_failure.stderr
    m = re.search(r"complete failure of motor 2 reported \(status stamped ([\d.]+) s\): allocation reconfigured "
                  r"without it at sample t = ([\d.]+) s.*; handled ([\d.]+) ms behind schedule", err)
    assert m, err[-4000:]
    t_status, t_sample = float(m.group(1)), float(m.group(2))
    print(f"status {t_status:.3f} s, reconfigured at sample {t_sample:.3f} s ({1e3 * (t_sample - t_status):.0f} ms "
          f"of simulated time, the chain's lag included), handled {m.group(3)} ms behind schedule; "
          f"rc {realtime_failure.returncode}")
    assert FAULT_S < t_status <= t_sample
    late = re.search(r"realtime pacing: (\d+) of (\d+) samples more than a period late; (\d+) of (\d+) "
                     r"fault_status messages handled while behind schedule", err)
    if not late:
        pytest.skip("the run kept real time on this machine: the behind-schedule path was not exercised")
    print(late.group(0))
    assert int(late.group(3)) > 0, late.group(0)


def test_the_exit_code_says_whether_the_realtime_run_lost_anything(realtime_failure):
    p = realtime_failure
    lost = re.search(r"messages missing from the recording\b(.*)", p.stderr)    # (any wording)
    print(lost.group(1) if lost else "nothing lost", "rc", p.returncode)
    if lost:
        assert p.returncode == 3, p.stderr[-3000:]
        assert "lost more samples than --max-loss 0 allows (0 a topic): " in p.stderr
    else:
        assert p.returncode == 0, p.stderr[-3000:]


def test_a_run_that_loses_messages_exits_3_naming_the_counts(tmp_path):
    sc = gh.write_scenario(tmp_path / "short.yaml", name="short", duration_s=2.0, gusts=[])
    p = gh.run_orchestrator("--scenario", str(sc), "--pacing", "realtime", "--realtime-factor", "4", "--precompute",
                            "--no-figures", "-q", domain=gh.new_domain_id(), tag=uuid.uuid4().hex)
    print(p.stderr[-1500:])
    assert p.returncode == 3, p.stderr[-3000:]
    verdict = re.search(r"lost more samples than --max-loss 0 allows \(0 a topic\): .*" + LOSS_LINE, p.stderr)
    assert verdict and int(verdict.group(2)) > 0 and verdict.group(3) == "1001", p.stderr[-3000:]
    # the simulator's own count, in the same terms (its subscription, not the recorder's)
    sim = re.search(r"\[simulator\].*fault_status lost: " + LOSS_LINE, p.stderr)
    assert sim and sim.group(3) == "1001" and int(sim.group(2)) > 0, p.stderr[-3000:]
    assert "Traceback" not in p.stderr
