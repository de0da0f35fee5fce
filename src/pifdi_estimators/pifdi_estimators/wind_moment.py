"""Wind-moment laws of eq. (2): body moment [N m] from the air-relative wind [m/s].

``v_rel_n = v_wind_n - v_n`` is the air-relative wind (NED, m/s): the velocity of the air
seen from the vehicle. Two laws, selectable for the truth plant and the estimators
separately:

``paper_eq2`` (as written in the paper, frames mixed)::

    d_wind = C_moment (.) v_rel_n        (NED x -> roll, NED y -> pitch, NED z -> yaw)

``flapping`` (physically consistent rotor flapping): the air-relative velocity is
rotated into the body frame, ``v_b = R^T v_rel_n``; air moving towards -x_b (vehicle
moving forward) pitches the nose up, air moving towards -y_b rolls left::

    d_wind = [ C_x v_b,y,  -C_y v_b,x,  C_z v_b,z ]
"""
from __future__ import annotations

import numpy as np

LAWS = ("paper_eq2", "flapping")


def wind_moment(law: str, c_moment_n_s: np.ndarray, v_rel_n_m_s: np.ndarray,
                R_nb: np.ndarray | None = None) -> np.ndarray:
    """(B, 3) wind moment in body FRD [N m] for (B, 3) air-relative wind NED [m/s].

    ``R_nb`` (B, 3, 3) body->NED rotation, needed by the ``flapping`` law.
    """
    c = np.asarray(c_moment_n_s, dtype=float)
    if law == "paper_eq2":
        return v_rel_n_m_s * c
    if law == "flapping":
        if R_nb is None:
            raise ValueError("the flapping law needs the attitude R_nb")
        v_b = np.einsum("bji,bj->bi", R_nb, v_rel_n_m_s)  # R^T v
        return np.stack([c[0] * v_b[:, 1], -c[1] * v_b[:, 0], c[2] * v_b[:, 2]], axis=-1)
    raise ValueError(f"unknown wind-moment law {law!r}; known: {list(LAWS)}")
