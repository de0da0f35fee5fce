"""ArduPilot SITL's motor-failure injection by RC passthrough, and the failed motor's command rebuilt.

The injection: ``SERVOn_FUNCTION`` of a motor's channel is set to 1 (RCPassThru) in flight, so
the channel outputs the RC input instead of the mixer's command; the logged RCOU of that
channel is then what the motor got, not what was asked of it. :func:`find_passthrough`
reads it from the parameter changes (PARM records); it ends when the function is set back
to the motor's.

The rebuild (:func:`rebuild_command`): the mixer gives every motor's thrust fraction
t_i = P_i w from one command w = (collective, roll, pitch, yaw) (P = pinv(A), A the
allocation matrix of the geometry: the rows of P span the same space as ArduPilot's
throttle / roll / pitch / yaw factors). Over the injection the N - 1 other motors' t are
known. With six or eight motors they determine w (least squares, 5 or 7 equations, 4
unknowns) and the failed motor's command is t_j = P_j w. On a quad (3 equations) one
direction is not determined: the yaw command is held at its value in the last sample
before the injection and the collective, roll and pitch are solved from the three others.
t_j is clipped to [0, 1] and taken back through the thrust curve to u. ArduPilot's own
mixer limits (yaw headroom, saturation priorities) are not modelled.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RC_PASSTHRU = 1


@dataclass
class Passthrough:
    motor: int            # 1-based pifdi (= ArduPilot) motor number
    channel: int          # 1-based servo channel
    t_on_us: int
    t_off_us: int | None  # None: until the end of the log


def motor_function(motor: int) -> int:
    """ArduPilot's SERVOn_FUNCTION of Motor1..12."""
    return 32 + motor if motor <= 8 else 73 + motor


def find_passthrough(params, changes, channels: list[int]) -> list[Passthrough]:
    """Every interval in which a motor channel's SERVOn_FUNCTION was RC passthrough."""
    motor_of_channel = {c + 1: i + 1 for i, c in enumerate(channels)}
    out: list[Passthrough] = []
    open_: dict[int, Passthrough] = {}
    for t, name, value in changes:
        if not (name.startswith("SERVO") and name.endswith("_FUNCTION")):
            continue
        try:
            ch = int(name[5:-9])
        except ValueError:
            continue
        if ch not in motor_of_channel:
            continue
        motor = motor_of_channel[ch]
        if int(value) == RC_PASSTHRU and ch not in open_:
            open_[ch] = Passthrough(motor, ch, int(t), None)
            out.append(open_[ch])
        elif int(value) == motor_function(motor) and ch in open_:
            open_.pop(ch).t_off_us = int(t)
    return out


def rebuild_command(t_us: np.ndarray, frac: np.ndarray, motor: int, t_on_us: int, t_off_us: int | None,
                    allocation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rebuilt thrust fractions (n, N), mask of the rebuilt samples) for 1-based ``motor``."""
    j = motor - 1
    mask = t_us >= t_on_us
    if t_off_us is not None:
        mask &= t_us < t_off_us
    out = np.array(frac, dtype=float, copy=True)
    if not mask.any():
        return out, mask
    p = np.linalg.pinv(allocation)                 # (N, 4): t = P w
    others = [i for i in range(p.shape[0]) if i != j]
    p_o = p[others]
    rows = np.flatnonzero(mask)
    t_o = frac[rows][:, others].T                 # (N-1, n)
    if np.linalg.matrix_rank(p_o) == 4:
        w = np.linalg.lstsq(p_o, t_o, rcond=None)[0]
    else:
        before = np.flatnonzero(t_us < t_on_us)
        yaw0 = np.linalg.lstsq(p, frac[before[-1]], rcond=None)[0][3] if before.size else 0.0
        w = np.vstack([np.linalg.lstsq(p_o[:, :3], t_o - p_o[:, 3:] * yaw0, rcond=None)[0],
                       np.full((1, rows.size), yaw0)])
    out[rows, j] = np.clip(p[j] @ w, 0.0, 1.0)
    return out, mask
