"""Figures of a run (paper Figs. 4–6 and diagnostics) and its animation, from the per-tick log.

All functions take the ``log`` of a :class:`quadgen.sim.SimResult` (or the loaded ``log.npz``)
and write files; matplotlib runs on the non-interactive Agg backend.

* :func:`snapshots`  — Fig. 4 / Fig. 6: 3D panels at the snapshot times; the first panel shows
  every obstacle, the later ones the obstacles sensed up to that time (static field) or the
  obstacles sensed at that time, with the others that exist then drawn faint (dynamic field);
  reference dashed red, trajectory solid black.
* :func:`errors`     — Fig. 5: ‖e_x‖ and ‖e_R‖ against time, shaded where the QP was relaxed
  (slack used) or fell back.
* :func:`inputs`     — F and M against their bounds.
* :func:`barriers`   — ĥ_j(t) of every sensed obstacle and the clearance along the trajectory.
* :func:`animate`    — GIF (PillowWriter), plus MP4 when ffmpeg is available.
* :func:`write_all`  — all of the above into a run folder; returns the paths.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import animation  # noqa: E402

# lines are drawn above the spheres (computed_zorder=False): the trajectory stays readable
REF_STYLE = dict(color="red", linestyle="--", linewidth=1.3, zorder=5)
TRAJ_STYLE = dict(color="black", linestyle="-", linewidth=1.5, zorder=6)
SENSED_COLOR = "tab:green"
OTHER_COLOR = "tab:gray"

_U, _V = np.meshgrid(np.linspace(0, 2 * np.pi, 16), np.linspace(0, np.pi, 9))
_SPHERE = np.stack([np.cos(_U) * np.sin(_V), np.sin(_U) * np.sin(_V), np.cos(_V)])


def _get(log, key, default=None):
    try:
        return np.asarray(log[key])
    except KeyError:
        return default


def obstacle_positions(log, t):
    """(N, 3) centres at time t and (N,) bool 'exists at t' from the log's obstacle arrays."""
    c, v, tl = log["obs_centers"], log["obs_velocities"], log["obs_t_launch"]
    skipped = _get(log, "obs_skipped", np.zeros(len(c), bool))
    dt = np.where(np.isfinite(tl), np.maximum(t - tl, 0.0), t)
    return c + v * dt[:, None], (tl <= t) & ~skipped


def _is_dynamic(log):
    return bool(np.any(np.isfinite(log["obs_t_launch"])) or np.any(log["obs_velocities"] != 0.0))


def _sphere(ax, c, r, color, alpha):
    return ax.plot_surface(c[0] + r * _SPHERE[0], c[1] + r * _SPHERE[1], c[2] + r * _SPHERE[2],
                           color=color, alpha=alpha, linewidth=0, edgecolor="none", antialiased=False,
                           shade=True, zorder=1)


def _limits(log, full=False):
    """Axis box: trajectory and reference, plus every static obstacle, or (dynamic field) the
    sensing range around the reference, where the obstacles that matter fly."""
    pts = [log["X"][:, 0:3], log["xd"]]
    c, r = log["obs_centers"], log["obs_radii"]
    if _is_dynamic(log) and not full:
        rs = float(_get(log, "sensing_range", np.array(2.0)))
        P = np.concatenate(pts)
        lo, hi = P.min(0) - rs, P.max(0) + rs
    else:
        if len(c):
            pts += [c - r[:, None], c + r[:, None]]
        P = np.concatenate(pts)
        lo, hi = P.min(0) - 0.3, P.max(0) + 0.3
    lo[2] = max(lo[2], 0.0) if lo[2] > -0.3 else lo[2]
    return lo, hi


def _inside(c, r, lo, hi):
    """Spheres whose centre lies in the axis box (mplot3d does not clip surfaces)."""
    return np.all((c >= lo - 0.5 * r[:, None]) & (c <= hi + 0.5 * r[:, None]), axis=1)


def _setup_3d(ax, lo, hi, title):
    ax.set_xlim(lo[0], hi[0]); ax.set_ylim(lo[1], hi[1]); ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(hi - lo)
    ax.set_xlabel("x [m]", labelpad=-8); ax.set_ylabel("y [m]", labelpad=-6); ax.set_zlabel("z [m]", labelpad=-8)
    ax.tick_params(labelsize=6, pad=-2)
    ax.set_title(title, fontsize=9)


def _sensed(log):
    s = _get(log, "sensed")
    if s is not None:
        return s.astype(bool)
    h = _get(log, "h")
    if h is None or h.size == 0:
        return np.zeros((len(log["F"]), len(log["obs_radii"])), bool)
    return np.isfinite(h)


def _tick(log, t):
    return int(np.clip(np.searchsorted(log["t"], t - 1e-9), 0, len(log["t"]) - 1))


def snapshots(log, path, times, *, title=None, view=(28, -62)):
    """Fig. 4 / Fig. 6 style snapshot panels at ``times``; writes ``path`` (PNG)."""
    times = list(times)
    n = len(times)
    cols = min(n, 3)
    rows = int(np.ceil(n / cols))
    fig = plt.figure(figsize=(4.6 * cols, 4.2 * rows))
    lo, hi = _limits(log)
    sensed = _sensed(log)
    ever = np.maximum.accumulate(sensed, axis=0) if len(sensed) else sensed
    dynamic = _is_dynamic(log)
    X, xd, t_log = log["X"], log["xd"], log["t"]
    for i, t in enumerate(times):
        ax = fig.add_subplot(rows, cols, i + 1, projection="3d", computed_zorder=False)
        k = _tick(log, t)
        ks = min(k, len(sensed) - 1)
        centers, exists = obstacle_positions(log, t_log[k])
        radii = log["obs_radii"]
        plo, phi = lo, hi
        if i == 0 and dynamic:  # the setup: every obstacle at its launch point
            plo, phi = _limits(log, full=True)
            centers = log["obs_centers"]
            exists = ~_get(log, "obs_skipped", np.zeros(len(radii), bool))
        inside = _inside(centers, radii, plo, phi)
        for j in range(len(radii)):
            if not exists[j] or not inside[j]:
                continue
            now = bool(sensed[ks, j]) if len(sensed) else False
            if i == 0:
                _sphere(ax, centers[j], radii[j], SENSED_COLOR if now else OTHER_COLOR, 0.35)
            elif dynamic:
                _sphere(ax, centers[j], radii[j], SENSED_COLOR if now else OTHER_COLOR, 0.55 if now else 0.12)
            elif ever[ks, j]:
                _sphere(ax, centers[j], radii[j], SENSED_COLOR, 0.55 if now else 0.3)
        ax.plot(*xd.T, **REF_STYLE, label="reference")
        ax.plot(*X[: k + 1, 0:3].T, **TRAJ_STYLE, label="trajectory")
        p = X[k, 0:3]
        b3 = X[k, 6:15].reshape(3, 3)[:, 2]
        ax.scatter(*p, color="blue", s=14, depthshade=False, zorder=7)
        ax.quiver(*p, *(0.6 * b3), color="blue", linewidth=1.2, zorder=7)
        ax.view_init(*view)
        if i == 0:
            label = "all obstacles" + (" at their launch points" if dynamic else "")
        else:
            label = "sensed obstacles" if not dynamic else "sensed (green) / others"
        _setup_3d(ax, plo, phi, f"t = {t_log[k]:.2f} s — {label}")
        if i == 0:
            ax.legend(loc="upper left", fontsize=7)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def _shade(ax, t, mask, color, label):
    """Shade the tick intervals where mask is True."""
    if not np.any(mask):
        return
    m = np.concatenate([[False], mask, [False]]).astype(int)
    starts = np.flatnonzero(np.diff(m) == 1)
    ends = np.flatnonzero(np.diff(m) == -1)
    dt = t[1] - t[0] if len(t) > 1 else 0.0
    for a, b in zip(starts, ends):
        ax.axvspan(t[a], t[b - 1] + dt, color=color, alpha=0.25, linewidth=0,
                   label=label if a == starts[0] else None)


def errors(log, path, *, title=None):
    """Fig. 5: ‖e_x‖ and ‖e_R‖ against time, shaded where tracking is relaxed."""
    t = log["t"]
    st = log["status"]
    tt = t[:-1]
    fig, axs = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    axs[0].plot(t, log["e_x"], color="black", linewidth=1.0)
    axs[0].set_ylabel(r"$\|e_x\|$ [m]")
    axs[1].plot(tt, log["e_R"], color="black", linewidth=1.0)
    axs[1].set_ylabel(r"$\|e_R\|$")
    axs[1].set_xlabel("t [s]")
    for ax in axs:
        _shade(ax, tt, st == 1, "tab:orange", "relaxed (CBF slack > 0)")
        _shade(ax, tt, st == 2, "tab:red", "fallback")
        ax.grid(alpha=0.3)
        ax.set_xlim(t[0], t[-1])
        ax.set_ylim(bottom=0.0)
    handles, labels = axs[0].get_legend_handles_labels()
    if handles:
        axs[0].legend(loc="upper right", fontsize=8)
    axs[0].set_title(title or "tracking errors", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def inputs(log, path, *, F_max=50.0, M_max=0.038, title=None):
    """Thrust and moments against their bounds."""
    t = log["t"][:-1]
    M_max = np.broadcast_to(np.asarray(M_max, dtype=float), (3,))
    fig, axs = plt.subplots(4, 1, figsize=(8, 7.5), sharex=True)
    axs[0].plot(t, log["F"], color="black", linewidth=0.9, label="F")
    Fc = _get(log, "F_c")
    if Fc is not None and np.any(np.isfinite(Fc)):
        axs[0].plot(t, Fc, color="tab:blue", linewidth=0.8, linestyle=":", label=r"$F_c$ (position level)")
    for b in (0.0, F_max):
        axs[0].axhline(b, color="tab:red", linestyle="--", linewidth=0.8)
    Fmax_seen = float(np.nanmax(log["F"])) if len(t) else 1.0
    axs[0].set_ylim(-0.5, max(min(F_max, 1.3 * Fmax_seen), 6.0) + 0.5)
    axs[0].set_ylabel("F [N]")
    axs[0].legend(loc="upper right", fontsize=7)
    for i in range(3):
        ax = axs[i + 1]
        ax.plot(t, log["M"][:, i], color="black", linewidth=0.8)
        for s in (-1, 1):
            ax.axhline(s * M_max[i], color="tab:red", linestyle="--", linewidth=0.8)
        ax.set_ylim(-1.2 * M_max[i], 1.2 * M_max[i])
        ax.set_ylabel(f"$M_{i + 1}$ [N m]")
    axs[-1].set_xlabel("t [s]")
    for ax in axs:
        ax.grid(alpha=0.3)
    axs[0].set_title(title or "inputs and bounds (dashed)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def barriers(log, path, *, title=None):
    """ĥ_j(t) of every obstacle while sensed, and the clearance ‖x − x_o‖ − radius (min over obstacles)."""
    t = log["t"][:-1]
    h = _get(log, "h")
    fig, axs = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    any_h = False
    if h is not None and h.size:
        cmap = plt.get_cmap("tab20")
        for j in range(h.shape[1]):
            if np.any(np.isfinite(h[:, j])):
                axs[0].plot(t, h[:, j], linewidth=0.9, color=cmap(j % 20), label=f"#{j}")
                any_h = True
    axs[0].axhline(0.0, color="tab:red", linestyle="--", linewidth=0.8)
    axs[0].set_ylabel(r"$\hat h_j$ (while sensed)")
    if any_h:
        axs[0].set_yscale("symlog", linthresh=1.0, linscale=1.5)
        top = float(np.nanmax(h))
        ticks = [v for v in (-2, -1, -0.5, 0, 0.5, 1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000)
                 if float(np.nanmin(h)) - 1 <= v <= 1.5 * top]
        axs[0].set_yticks(ticks)
        axs[0].set_yticklabels([f"{v:g}" for v in ticks])
        if h.shape[1] <= 20:
            axs[0].legend(fontsize=6, ncol=4, loc="upper right")
    else:
        axs[0].text(0.5, 0.5, "no obstacle sensed", transform=axs[0].transAxes, ha="center")
    c = log["clearance"]
    if np.any(np.isfinite(c)):
        axs[1].plot(t, np.where(np.isfinite(c), c, np.nan), color="black", linewidth=1.0)
        axs[1].axhline(0.0, color="tab:red", linestyle="--", linewidth=0.8)
        k = int(np.nanargmin(np.where(np.isfinite(c), c, np.nan)))
        axs[1].plot(t[k], c[k], "o", color="tab:red", markersize=4)
        axs[1].annotate(f"min {c[k]:.3f} m at {t[k]:.2f} s", (t[k], c[k]), textcoords="offset points",
                        xytext=(6, 6), fontsize=8)
        axs[1].set_ylim(bottom=min(0.0, float(np.nanmin(c))) - 0.05)
    axs[1].set_ylabel("clearance [m]")
    axs[1].set_xlabel("t [s]")
    for ax in axs:
        ax.grid(alpha=0.3)
    axs[0].set_title(title or "barrier values and clearance", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def animate(log, path, *, fps=15, speed=1.0, sensing_range=None, dpi=80, mp4=True, max_frames=None,
            view=(28, -62)):
    """GIF of the flight (``speed`` × real time at ``fps``); also ``.mp4`` next to it when
    ffmpeg is available and ``mp4``. Returns the list of written paths."""
    path = Path(path)
    t_log = log["t"]
    T = float(t_log[-1])
    n_frames = max(2, int(round(T / speed * fps)) + 1)
    if max_frames:
        n_frames = min(n_frames, int(max_frames))
    frame_t = np.linspace(0.0, T, n_frames)
    sensed = _sensed(log)
    X, xd = log["X"], log["xd"]
    radii = log["obs_radii"]
    dynamic = _is_dynamic(log)
    rs = float(sensing_range) if sensing_range is not None else float(_get(log, "sensing_range", np.array(2.0)))
    lo, hi = _limits(log)

    fig = plt.figure(figsize=(7.5, 6.0))
    ax = fig.add_subplot(1, 1, 1, projection="3d", computed_zorder=False)
    ax.plot(*xd.T, **REF_STYLE)
    traj, = ax.plot([], [], [], **TRAJ_STYLE)
    dot, = ax.plot([], [], [], "o", color="blue", markersize=4, zorder=7)
    thrust, = ax.plot([], [], [], color="blue", linewidth=1.5, zorder=7)
    ring, = ax.plot([], [], [], color="tab:blue", linewidth=0.6, alpha=0.6, zorder=4)
    text = ax.text2D(0.02, 0.95, "", transform=ax.transAxes, fontsize=9)
    ax.view_init(*view)
    _setup_3d(ax, lo, hi, "")
    th = np.linspace(0, 2 * np.pi, 60)

    static_surfs = []
    if not dynamic:
        for j in range(len(radii)):
            static_surfs.append(_sphere(ax, log["obs_centers"][j], radii[j], OTHER_COLOR, 0.12))
    dyn_surfs = []

    def draw(i):
        t = frame_t[i]
        k = _tick(log, t)
        ks = min(k, len(sensed) - 1) if len(sensed) else 0
        traj.set_data_3d(X[: k + 1, 0], X[: k + 1, 1], X[: k + 1, 2])
        p = X[k, 0:3]
        dot.set_data_3d([p[0]], [p[1]], [p[2]])
        b3 = X[k, 6:15].reshape(3, 3)[:, 2]
        q = p + 0.6 * b3
        thrust.set_data_3d([p[0], q[0]], [p[1], q[1]], [p[2], q[2]])
        ring.set_data_3d(p[0] + rs * np.cos(th), p[1] + rs * np.sin(th), np.full_like(th, p[2]))
        now = sensed[ks] if len(sensed) else np.zeros(len(radii), bool)
        if dynamic:
            for s in dyn_surfs:
                s.remove()
            dyn_surfs.clear()
            centers, exists = obstacle_positions(log, t_log[k])
            for j in np.flatnonzero(exists & _inside(centers, radii, lo, hi)):
                dyn_surfs.append(_sphere(ax, centers[j], radii[j], SENSED_COLOR if now[j] else OTHER_COLOR,
                                         0.6 if now[j] else 0.2))
        else:
            for j, s in enumerate(static_surfs):
                s.set_facecolor(SENSED_COLOR if now[j] else OTHER_COLOR)
                s.set_alpha(0.6 if now[j] else 0.12)
        st = int(log["status"][min(k, len(log["status"]) - 1)]) if len(log["status"]) else 0
        text.set_text(f"t = {t_log[k]:5.2f} s   sensed {int(now.sum())}   "
                      f"{('optimal', 'relaxed', 'fallback')[st]}")

    written = []
    writer = animation.PillowWriter(fps=fps)
    with writer.saving(fig, str(path), dpi):
        for i in range(n_frames):
            draw(i)
            writer.grab_frame()
    written.append(path)
    if mp4 and animation.FFMpegWriter.isAvailable():
        mp4_path = path.with_suffix(".mp4")
        w = animation.FFMpegWriter(fps=fps)
        with w.saving(fig, str(mp4_path), dpi):
            for i in range(n_frames):
                draw(i)
                w.grab_frame()
        written.append(mp4_path)
    plt.close(fig)
    return written


def write_all(log, out_dir, *, name="run", snapshot_times=None, F_max=50.0, M_max=0.038,
              animation_kw=None, animate_run=True):
    """Every figure of a run (and the animation) into ``out_dir``; returns {name: path}."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    T = float(log["t"][-1])
    if snapshot_times is None:
        snapshot_times = np.linspace(0.0, T, 6 if _is_dynamic(log) else 5)
    snapshot_times = [min(float(s), T) for s in snapshot_times]
    fig_no = "fig6" if _is_dynamic(log) else "fig4"
    paths = {
        "snapshots": snapshots(log, out / f"{fig_no}_snapshots.png", snapshot_times,
                               title=f"{name}: reference (red dashed) and trajectory (black)"),
        "errors": errors(log, out / "fig5_errors.png", title=f"{name}: tracking errors"),
        "inputs": inputs(log, out / "inputs.png", F_max=F_max, M_max=M_max, title=f"{name}: inputs and bounds (dashed)"),
        "barriers": barriers(log, out / "barriers.png", title=f"{name}: barrier values ĥ_j and clearance"),
    }
    if animate_run:
        files = animate(log, out / "animation.gif", **(animation_kw or {}))
        paths["animation"] = files[0]
        if len(files) > 1:
            paths["animation_mp4"] = files[1]
    return paths
