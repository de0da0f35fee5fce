"""PNG figures matching the paper's Fig. 3 (disturbance decoupling), Fig. 4 (flight
response) and Fig. 5 (3-D trajectory with the wind field), from one trial's records."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import numpy as np

PHASE_COLOURS = {"P1": "#e8f4ea", "P2": "#fdf1dc", "P3": "#fbe3e3", "P4": "#e6ecf7"}
AXES = ("roll", "pitch", "yaw")


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _phases(ax, phases, fault_t):
    for name, (a, b) in phases.items():
        ax.axvspan(a, b, color=PHASE_COLOURS.get(name, "#eeeeee"), zorder=0)
        ax.text((a + b) / 2, 1.0, name, transform=ax.get_xaxis_transform(), ha="center", va="bottom", fontsize=7)
    ax.axvline(fault_t, color="red", lw=1.0)
    ax.grid(alpha=0.3)


def fig3_decoupling(rec: Mapping[str, Any], phases, fault_t, threshold, path, t_det=None):
    plt = _plt()
    t = rec["t_s"]
    fig, axs = plt.subplots(3, 3, figsize=(13, 8), sharex=True)
    rows = (("d_total_n_m", "DOB total disturbance"), ("d_wind_n_m", "EKF wind moment"),
            ("d_fault_n_m", "decoupled fault residual"))
    for r, (key, label) in enumerate(rows):
        for c in range(3):
            ax = axs[r, c]
            _phases(ax, phases, fault_t)
            ax.plot(t, rec[key][:, c], lw=0.8, label="estimate")
            if key == "d_wind_n_m" and "wind_moment_n_m" in rec:
                ax.plot(t, rec["wind_moment_n_m"][:, c], lw=0.8, color="k", alpha=0.6, label="truth")
            if key == "d_total_n_m" and "wind_moment_n_m" in rec:
                ax.plot(t, rec["wind_moment_n_m"][:, c] + rec["fault_moment_n_m"][:, c], lw=0.8, color="k",
                        alpha=0.6, label="truth (wind + fault)")
            if key == "d_fault_n_m" and "fault_moment_n_m" in rec:
                ax.plot(t, rec["fault_moment_n_m"][:, c], lw=0.8, color="k", alpha=0.6, label="truth fault moment")
            if r == 0:
                ax.set_title(f"({'abc'[c] if c < 2 else 'g'}) {AXES[c]}" if False else f"{AXES[c]} axis")
            if c == 0:
                ax.set_ylabel(f"{label}\n[N m]")
            if r == 2:
                ax.set_xlabel("t [s]")
            if r == 2 and t_det is not None and np.isfinite(t_det):
                ax.axvline(t_det, color="purple", ls="--", lw=1.0, label=f"detected {t_det:.3f} s")
        axs[r, 2].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"Fig. 3 (pifdi): DOB total disturbance, EKF wind moment and decoupled residual "
                 f"(threshold on ||d_fault|| = {threshold:.3f} N m)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig4_flight(rec, phases, fault_t, path):
    plt = _plt()
    t = rec["t_s"]
    fig, axs = plt.subplots(2, 3, figsize=(13, 6), sharex=True)
    eu, ed, w = np.rad2deg(rec["euler_rad"]), np.rad2deg(rec["euler_des_rad"]), np.rad2deg(rec["omega_b_rad_s"])
    for c in range(3):
        _phases(axs[0, c], phases, fault_t)
        axs[0, c].plot(t, eu[:, c], lw=0.8, label="attitude")
        axs[0, c].plot(t, ed[:, c], lw=0.8, ls="--", label="setpoint")
        axs[0, c].set_title(f"{AXES[c]} [deg]")
        _phases(axs[1, c], phases, fault_t)
        axs[1, c].plot(t, w[:, c], lw=0.8, color="tab:green")
        axs[1, c].set_title(f"body rate {'pqr'[c]} [deg/s]")
        axs[1, c].set_xlabel("t [s]")
    axs[0, 0].legend(fontsize=7)
    fig.suptitle("Fig. 4 (pifdi): attitude and body rates under gust and 20 % thrust loss")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig5_trajectory(rec, fault_t, path, t_det=None, strobe_s=1.0):
    plt = _plt()
    from pifdi_estimators.frames import euler_to_quat, quat_to_rotmat
    t, p = rec["t_s"], rec["p_n_m"]
    # plot in a north-east-up frame for readability
    x, y, z = p[:, 0], p[:, 1], -p[:, 2]
    fig = plt.figure(figsize=(9, 7))
    ax = fig.add_subplot(111, projection="3d")
    ax.plot(x, y, z, lw=1.0, color="tab:blue", label="trajectory")
    # wind field: arrows on a horizontal grid below the vehicle, coloured by time of sampling
    wind = rec["wind_n_m_s"]
    span = max(1.0, float(np.ptp(x)), float(np.ptp(y)))
    gx, gy = np.meshgrid(np.linspace(x.min() - span / 2, x.max() + span / 2, 4),
                         np.linspace(y.min() - span / 2, y.max() + span / 2, 4))
    for tk, col in ((2.0, "tab:gray"), (fault_t, "tab:orange")):
        k = int(np.searchsorted(t, tk))
        k = min(k, t.size - 1)
        wv = wind[k] / max(np.linalg.norm(wind[k]), 1e-9) * span * 0.3
        ax.quiver(gx, gy, np.full_like(gx, z.min() - 0.2), wv[0], wv[1], -wv[2], color=col, alpha=0.6,
                  label=f"wind at t = {tk:.0f} s ({np.linalg.norm(wind[k]):.1f} m/s)")
    # attitude markers: body x (red) and y (green) axes every strobe_s
    eu = rec["euler_rad"]
    L = span * 0.08
    for tk in np.arange(t[0], t[-1], strobe_s):
        k = int(np.searchsorted(t, tk))
        R = quat_to_rotmat(euler_to_quat(eu[k, 0], eu[k, 1], eu[k, 2])[None])[0]
        for axis, col in ((0, "r"), (1, "g")):
            d = R[:, axis] * L
            ax.plot([x[k] - d[0], x[k] + d[0]], [y[k] - d[1], y[k] + d[1]], [z[k] + d[2], z[k] - d[2]],
                    color=col, lw=1.2)
        ax.plot([x[k], x[k]], [y[k], y[k]], [z.min() - 0.2, z[k]], color="gray", lw=0.4, alpha=0.5)
    kf = int(np.searchsorted(t, fault_t))
    ax.scatter([x[kf]], [y[kf]], [z[kf]], color="red", s=40, label=f"fault injected {fault_t:.2f} s")
    if t_det is not None and np.isfinite(t_det):
        kd = int(np.searchsorted(t, t_det))
        ax.scatter([x[kd]], [y[kd]], [z[kd]], color="purple", marker="^", s=60,
                   label=f"detected {t_det:.3f} s (+{t_det - fault_t:.3f} s)")
        ax.plot([x[kd], x[kd]], [y[kd], y[kd]], [z.min() - 0.2, z[kd]], color="purple", lw=1.0)
    ax.set_xlabel("north [m]")
    ax.set_ylabel("east [m]")
    ax.set_zlabel("altitude [m]")
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title("Fig. 5 (pifdi): trajectory, wind field, attitude markers (body x red, y green)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_case1_figures(rec, phases, fault_t, threshold, out_dir, t_det=None) -> list[str]:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    p = out / "fig3_decoupling.png"
    fig3_decoupling(rec, phases, fault_t, threshold, p, t_det)
    paths.append(str(p))
    if "euler_rad" in rec:
        p = out / "fig4_flight.png"
        fig4_flight(rec, phases, fault_t, p)
        paths.append(str(p))
        p = out / "fig5_trajectory.png"
        fig5_trajectory(rec, fault_t, p, t_det)
        paths.append(str(p))
    return paths


# ------------------------------------------------------------------ Monte Carlo figures
def _save(plt, fig, path: Path) -> str:
    """Lay out, write (110 dpi) and close ``fig``; return its path as a string."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


def _residual_panel(ax, x, y, true, mixer, colours, title) -> None:
    """One Fig. 6 panel: residuals (x, y) coloured by the true motor, with the -m_i directions."""
    N = mixer.shape[1]
    lim = np.nanpercentile(np.abs(np.concatenate([x, y])), 99) if np.isfinite(x).any() else 1.0
    lim = max(lim, 0.1) * 1.15
    for i in range(N):
        sel = (true == i + 1) & np.isfinite(x)
        ax.scatter(x[sel], y[sel], s=10, color=colours[i], label=f"motor {i + 1}")
        d = -mixer[:2, i] / np.linalg.norm(mixer[:2, i]) * lim * 0.95
        ax.plot([0, d[0]], [0, d[1]], color=colours[i], lw=1.5, ls="--")
        ax.text(d[0] * 1.02, d[1] * 1.02, f"-m{i + 1}", color=colours[i], fontsize=8)
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.axhline(0, color="k", lw=0.5)
    ax.axvline(0, color="k", lw=0.5)
    ax.set_xlabel("roll moment [N m]")
    ax.set_ylabel("pitch moment [N m]")
    ax.set_title(title)
    ax.grid(alpha=0.3)


def _fig6_residual_clusters(plt, faulty, mixer, out: Path) -> str:
    """Fig. 6: settled residuals on the roll-pitch plane, PI-FDI and the standard DOB."""
    N = mixer.shape[1]
    colours = plt.cm.tab10(np.arange(N) % 10)
    true = faulty["fault_motor"].astype(int)
    fig, axs = plt.subplots(1, 2, figsize=(13, 6))
    for ax, pre, title in ((axs[0], "", "PI-FDI decoupled residual"), (axs[1], "base_", "standard DOB (raw change)")):
        _residual_panel(ax, faulty[pre + "res_roll"], faulty[pre + "res_pitch"], true, mixer, colours, title)
    axs[0].legend(fontsize=7, loc="lower right")
    fig.suptitle("Fig. 6 (pifdi): settled residuals of detected faults, coloured by the true motor")
    return _save(plt, fig, out / "fig6_residual_clusters.png")


def _fig_confusion(plt, metrics, N: int, out: Path) -> str:
    """The isolation confusion matrices of PI-FDI and the standard DOB."""
    fig, axs = plt.subplots(1, 2, figsize=(12, 5))
    for ax, key, title in ((axs[0], "pifdi", "PI-FDI"), (axs[1], "standard_dob", "standard DOB")):
        c = np.array(metrics[key]["confusion"])
        ax.imshow(c, cmap="Blues")
        for (r, k), v in np.ndenumerate(c):
            ax.text(k, r, str(v), ha="center", va="center", fontsize=8,
                    color="white" if v > c.max() / 2 else "black")
        ax.set_xticks(range(N + 1), [str(i + 1) for i in range(N)] + ["missed"])
        ax.set_yticks(range(N), [str(i + 1) for i in range(N)])
        ax.set_xlabel("isolated motor")
        ax.set_ylabel("true motor")
        ax.set_title(f"{title}: isolation of detected faults")
    return _save(plt, fig, out / "confusion_matrix.png")


def _fig_latency_vs_severity(plt, faulty, out: Path) -> str:
    """Detection latency against the injected fault's size, both methods."""
    fig, ax = plt.subplots(figsize=(7, 5))
    size = np.abs(faulty.get("fault_size_frac", faulty["fault_fraction"]))    # a bias: its size / hover thrust
    for pre, lab, mk in (("", "PI-FDI", "o"), ("base_", "standard DOB", "x")):
        det = faulty[pre + "det_t"]
        ok = np.isfinite(det) & (det >= faulty["fault_t"])
        ax.scatter(100 * size[ok], det[ok] - faulty["fault_t"][ok], s=12, marker=mk, label=lab)
    bias = (faulty.get("fault_bias_n", np.zeros(1)) != 0).any()
    ax.set_xlabel("injected bias [% of the hover thrust]" if bias else "injected loss [% of the motor's thrust]")
    ax.set_ylabel("detection latency [s]")
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    ax.set_title("Detection latency against severity")
    return _save(plt, fig, out / "latency_vs_severity.png")


def _fig_detection_vs_wind(plt, faulty, out: Path) -> str:
    """Detection rate against the mean wind speed, both methods."""
    fig, ax = plt.subplots(figsize=(7, 5))
    edges = np.arange(0, 16.0, 2.5)
    centres = 0.5 * (edges[:-1] + edges[1:])
    for pre, lab in (("", "PI-FDI"), ("base_", "standard DOB")):
        det = faulty[pre + "det_t"]
        ok = np.isfinite(det) & (det >= faulty["fault_t"])
        rate = [ok[(faulty["mean_speed_m_s"] >= a) & (faulty["mean_speed_m_s"] < b)].mean()
                if ((faulty["mean_speed_m_s"] >= a) & (faulty["mean_speed_m_s"] < b)).any() else np.nan
                for a, b in zip(edges[:-1], edges[1:])]
        ax.plot(centres, 100 * np.array(rate), marker="o", label=lab)
    ax.set_xlabel("mean wind speed [m/s]")
    ax.set_ylabel("detection rate [%]")
    ax.set_ylim(-2, 102)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title("Detection rate against wind speed (5-40 % losses)")
    return _save(plt, fig, out / "detection_vs_wind.png")


def mc_figures(faulty, metrics, mixer, out_dir) -> list[str]:
    """Fig. 6 (residuals on the roll-pitch plane with the -m_i directions), the confusion
    matrices, latency against severity, detection rate against wind speed."""
    plt = _plt()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    N = mixer.shape[1]
    return [_fig6_residual_clusters(plt, faulty, mixer, out),
            _fig_confusion(plt, metrics, N, out),
            _fig_latency_vs_severity(plt, faulty, out),
            _fig_detection_vs_wind(plt, faulty, out)]


def complete_failure_figure(runs: Mapping[str, Mapping[str, np.ndarray]], out_dir, tolerance_m: float = 1.0) -> str:
    """Largest altitude deviation after a complete failure, per trial, sorted, for each
    failure strategy (``runs``: strategy -> Monte Carlo summary), with the tolerance line."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 5))
    for name, r in runs.items():
        dev = np.sort(np.asarray(r["max_alt_dev_after_fault_m"], dtype=float))
        held = int((dev <= tolerance_m).sum())
        ax.plot(np.arange(1, dev.size + 1), np.maximum(dev, 1e-3), marker=".",
                label=f"{name}: {held} / {dev.size} held")
    ax.axhline(tolerance_m, color="k", lw=0.8, ls="--")
    ax.set_yscale("log")
    ax.set_xlabel("trials, sorted by deviation")
    ax.set_ylabel("largest altitude deviation after the failure [m]")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    ax.set_title("Complete failures with the loop closed")
    fig.tight_layout()
    p = Path(out_dir) / "complete_failures_altitude.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return str(p)
