"""Fault modes beyond partial loss (complete failure, thrust bias), and the loss-versus-gain
ambiguity of mirror-image motors handled explicitly by the thrust-deficit sign test."""
import copy

import numpy as np
import pytest

from pifdi_estimators.airframe import build_airframe
from pifdi_estimators.pipeline import FdiConfig, IsolatorStage
from pifdi_sim.montecarlo import run_summary
from pifdi_sim.scenario import load_scenario
from pifdi_sim.simulation import merged_params

FAULTS = [  # (spec, expected motor, expected kind: 1 loss, 2 gain, 3 complete failure)
    ({"mode": "thrust_bias", "motor": 2, "bias_n": 1.2, "t_start_s": 6.0}, 2, 2),
    ({"mode": "thrust_bias", "motor": 5, "bias_n": -1.2, "t_start_s": 6.0}, 5, 1),
    ({"mode": "thrust_bias", "motor": 1, "bias_n": 1.2, "t_start_s": 6.0}, 1, 2),
    ({"mode": "complete_failure", "motor": 3, "t_start_s": 6.0}, 3, 3),
    ({"mode": "partial_loss", "motor": 4, "fraction": 0.2, "t_start_s": 6.0}, 4, 1),
]


@pytest.fixture(scope="module")
def results():
    p = merged_params(["config/presets/robust.yaml"], {"wind_ekf.backend": "vectorized"})
    assert FdiConfig.from_params(p).sign_test is True
    base = load_scenario("case1").trial
    trials = []
    for i, (f, _, _) in enumerate(FAULTS):
        t = copy.deepcopy(base)
        t.seed, t.fault, t.gusts = 100 + i, f, []       # 10 m/s mean wind + turbulence, no gust
        trials.append(t)
    return run_summary(p, trials, 8.0, 0.2327)


@pytest.mark.parametrize("i", range(len(FAULTS)))
def test_fault_mode_is_detected_isolated_signed_and_sized(results, i):
    spec, motor, kind = FAULTS[i]
    assert 6.0 <= results["det_t"][i] <= 6.1, spec             # detected within 0.1 s
    assert results["det_motor"][i] == motor, spec
    assert results["det_kind"][i] == kind, spec
    if spec["mode"] == "thrust_bias":                            # eq. 7 in newtons, signed
        assert results["sev_n"][i] == pytest.approx(-spec["bias_n"], abs=0.25)
    elif spec["mode"] == "complete_failure":
        assert results["sev_frac"][i] > 0.9
    else:
        assert results["sev_frac"][i] == pytest.approx(spec["fraction"], abs=0.03)


def test_without_the_sign_test_a_gain_reads_as_the_mirror_motors_loss():
    """Eq. 6 alone (loss-only): +1 N on motor 2 looks exactly like a loss on motor 1 (m_2 = -m_1)."""
    p = merged_params()
    af = build_airframe(p)
    d = (1.0 * af.mixer[:, 1])[None]                    # a gain on motor 2 moves the body along +m_2
    for sign_test, want in ((False, 0), (True, 1)):
        cfg = FdiConfig.from_params(dict(p, **{"isolation.sign_test": sign_test, "detector.arm_time_s": 0.0,
                                               "isolation.severity_delay_s": 0.0}))
        iso = IsolatorStage(af, cfg, 1, threshold_n_m=0.05)
        for k in range(20):
            out = iso.step(0.002 * k, d, np.zeros((1, 3)), np.full((1, 6), 3.27), thrust_deficit_n=np.array([-1.0]))
        assert out.motor_idx[0] == want, (sign_test, out.motor_idx)
        assert out.fault_kind[0] == (2 if sign_test else 1)
