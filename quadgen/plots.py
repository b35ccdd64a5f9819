"""Figures of a run (paper Figs. 4–6 and diagnostics) and its animation, from the per-tick log.

All functions take the ``log`` of a :class:`quadgen.sim.SimResult` (or the loaded ``log.npz``)
and write files; matplotlib runs on the non-interactive Agg backend.

* :func:`snapshots`  — Fig. 4 / Fig. 6: 3D panels at the snapshot times; the first panel shows
  every obstacle, the later ones the obstacles sensed up to that time (static field) or the
  obstacles sensed at that time, with the others that exist then drawn faint (dynamic field);
  reference dashed red, trajectory solid black.
* :func:`errors`     — Fig. 5: ‖e_x‖ and ‖e_R‖ against time, shaded where tracking is relaxed
  (a CBF row changed the command), where a CBF row needed its slack, and where the QP fell back.
* :func:`inputs`     — F and M against their bounds.
* :func:`barriers`   — ĥ_j(t) of every sensed obstacle and the clearance along the trajectory.
* :func:`topview`    — x–y view of the run (cross-sections of the static spheres at the flight
  altitude; for the dynamic field the obstacle paths and their closest approach).
* :func:`animate`    — 3D + following top view; GIF (PillowWriter), plus MP4 when ffmpeg exists.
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
STATUS_NAMES = ("optimal", "relaxed", "fallback")
OTHER_COLOR = "tab:gray"


def _save(fig, path):
    """Lay out, write as PNG (110 dpi) and close a figure; returns the path."""
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)

def _unit_sphere(nu, nv):
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, nu), np.linspace(0, np.pi, nv))
    return np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)])


_SPHERE = _unit_sphere(16, 9)
_SPHERE_COARSE = _unit_sphere(11, 7)  # animation frames: ~2x fewer polygons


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


def _sphere(ax, c, r, color, alpha, mesh=_SPHERE):
    return ax.plot_surface(c[0] + r * mesh[0], c[1] + r * mesh[1], c[2] + r * mesh[2],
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
    return _save(fig, path)


def _shade(ax, t, mask, color, label, alpha=0.25):
    """Shade the tick intervals where mask is True."""
    if not np.any(mask):
        return
    m = np.concatenate([[False], mask, [False]]).astype(int)
    starts = np.flatnonzero(np.diff(m) == 1)
    ends = np.flatnonzero(np.diff(m) == -1)
    dt = t[1] - t[0] if len(t) > 1 else 0.0
    for a, b in zip(starts, ends):
        ax.axvspan(t[a], t[b - 1] + dt, color=color, alpha=alpha, linewidth=0,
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
    active = _get(log, "safety_active")
    for ax in axs:
        if active is not None:
            _shade(ax, tt, active.astype(bool), "tab:blue", "tracking relaxed (a CBF row is active)", alpha=0.15)
        _shade(ax, tt, st == 1, "tab:orange", "QP relaxed (CBF slack > 0)")
        _shade(ax, tt, st == 2, "tab:red", "fallback")
        ax.grid(alpha=0.3)
        ax.set_xlim(t[0], t[-1])
        ax.set_ylim(bottom=0.0)
    handles, labels = axs[0].get_legend_handles_labels()
    if handles:
        axs[0].legend(loc="upper right", fontsize=8)
    axs[0].set_title(title or "tracking errors", fontsize=10)
    return _save(fig, path)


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
    top = max(min(F_max, 1.3 * Fmax_seen), 6.0) + 0.5
    axs[0].set_ylim(-0.5, top)
    if F_max > top:
        axs[0].text(0.01, 0.92, f"F_max = {F_max:g} N (off scale)", transform=axs[0].transAxes,
                    fontsize=7, color="tab:red", va="top")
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
    return _save(fig, path)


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
    return _save(fig, path)


def _slice_radius(centers, radii, z):
    """Radius of each sphere's cross-section with the horizontal plane at height z (0 if none)."""
    dz = z - centers[:, 2]
    return np.sqrt(np.maximum(radii * radii - dz * dz, 0.0))


def topview(log, path, *, title=None):
    """Top view (x–y): trajectory and reference over the obstacles. Static field: each sphere's
    cross-section at the reference altitude (filled; green if ever sensed) and its outline
    (dotted). Dynamic field: each obstacle's straight path and its sphere at the instant of its
    closest approach to the vehicle, with the vehicle's position then."""
    X, xd = log["X"], log["xd"]
    t_log = log["t"]
    c, r = log["obs_centers"], log["obs_radii"]
    sensed = _sensed(log)
    ever = sensed.any(axis=0) if len(sensed) else np.zeros(len(r), bool)
    fig, ax = plt.subplots(figsize=(7, 7))
    from matplotlib.patches import Circle

    if not _is_dynamic(log):
        z = float(np.median(xd[:, 2]))
        rz = _slice_radius(c, r, z)
        for j in range(len(r)):
            col = SENSED_COLOR if ever[j] else OTHER_COLOR
            ax.add_patch(Circle(c[j, :2], r[j], fill=False, linestyle=":", linewidth=0.7, color=col))
            if rz[j] > 0:
                ax.add_patch(Circle(c[j, :2], rz[j], color=col, alpha=0.45 if ever[j] else 0.25, linewidth=0))
        sub = f"filled: cross-sections at z = {z:.2f} m, dotted: outlines"
    else:
        T = t_log[-1]
        for j in range(len(r)):
            tl = log["obs_t_launch"][j]
            if _get(log, "obs_skipped", np.zeros(len(r), bool))[j] or tl > T:
                continue
            ts = t_log[t_log >= tl]
            P = c[j] + log["obs_velocities"][j] * (ts - tl)[:, None]
            d = np.linalg.norm(P - X[len(t_log) - len(ts):, 0:3], axis=1) - r[j]
            kk = int(np.argmin(d))
            col = SENSED_COLOR if ever[j] else OTHER_COLOR
            ax.plot(P[:, 0], P[:, 1], color=col, linewidth=0.7, alpha=0.7)
            ax.annotate("", P[min(len(P) - 1, 300), :2], P[0, :2],
                        arrowprops=dict(arrowstyle="->", color=col, linewidth=0.8))
            ax.add_patch(Circle(P[kk, :2], r[j], color=col, alpha=0.35, linewidth=0))
            q = X[len(t_log) - len(ts) + kk, 0:3]
            ax.plot(*q[:2], ".", color="blue", markersize=4)
            ax.annotate(f"{ts[kk]:.1f} s", P[kk, :2], fontsize=7, ha="center", va="center")
        sub = "obstacle paths; spheres at closest approach (blue dot: vehicle then)"
    ax.plot(xd[:, 0], xd[:, 1], **REF_STYLE, label="reference")
    ax.plot(X[:, 0], X[:, 1], **TRAJ_STYLE, label="trajectory")
    ax.set_aspect("equal")
    lo, hi = _limits(log)
    ax.set_xlim(lo[0], hi[0]); ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel("x [m]"); ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title((title or "top view") + "\n" + sub, fontsize=9)
    return _save(fig, path)


def animate(log, path, *, fps=10, speed=1.0, sensing_range=None, dpi=72, mp4=True, max_frames=None,
            view=(28, -62), window=3.0, progress=False):
    """Animation of the flight, ``speed`` × real time at ``fps``: a 3D view (left) and a top view
    following the vehicle (right; spheres cut at the vehicle's altitude, sensing range circle).
    Writes a GIF (PillowWriter) and, when ffmpeg is available and ``mp4``, an MP4 next to it.
    Returns the list of written paths."""
    from matplotlib.patches import Circle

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
    N = len(radii)
    dynamic = _is_dynamic(log)
    rs = float(sensing_range) if sensing_range is not None else float(_get(log, "sensing_range", np.array(2.0)))
    lo, hi = _limits(log)
    status = log["status"]

    fig = plt.figure(figsize=(11.0, 5.2))
    ax = fig.add_subplot(1, 2, 1, projection="3d", computed_zorder=False)
    ax2 = fig.add_subplot(1, 2, 2)
    fig.subplots_adjust(left=0.0, right=0.97, bottom=0.1, top=0.92, wspace=0.05)
    ax.plot(*xd.T, **REF_STYLE)
    traj, = ax.plot([], [], [], **TRAJ_STYLE)
    dot, = ax.plot([], [], [], "o", color="blue", markersize=4, zorder=7)
    thrust, = ax.plot([], [], [], color="blue", linewidth=1.5, zorder=7)
    ring, = ax.plot([], [], [], color="tab:blue", linewidth=0.6, alpha=0.6, zorder=4)
    ax.view_init(*view)
    _setup_3d(ax, lo, hi, "")
    title = fig.suptitle("", fontsize=10)
    th = np.linspace(0, 2 * np.pi, 60)

    # top view
    ax2.plot(xd[:, 0], xd[:, 1], **REF_STYLE, label="reference")
    traj2, = ax2.plot([], [], **TRAJ_STYLE, label="trajectory")
    dot2, = ax2.plot([], [], "o", color="blue", markersize=5, zorder=7)
    head2, = ax2.plot([], [], color="blue", linewidth=1.5, zorder=7)
    sense2 = Circle((0, 0), rs, fill=False, color="tab:blue", linestyle="--", linewidth=0.8, label="sensing range")
    ax2.add_patch(sense2)
    cut = [Circle((0, 0), 0.1, color=OTHER_COLOR, alpha=0.5, linewidth=0, visible=False) for _ in range(N)]
    outline = [Circle((0, 0), 0.1, fill=False, linestyle=":", linewidth=0.6, color=OTHER_COLOR, visible=False)
               for _ in range(N)]
    for pch in cut + outline:
        ax2.add_patch(pch)
    ax2.set_aspect("equal")
    ax2.set_xlabel("x [m]"); ax2.set_ylabel("y [m]")
    ax2.grid(alpha=0.3)
    ax2.legend(loc="lower right", fontsize=7)
    ax2.set_title("top view at the vehicle's altitude (spheres cut by the plane)", fontsize=8)

    static_surfs = []
    if not dynamic:
        for j in range(N):
            static_surfs.append(_sphere(ax, log["obs_centers"][j], radii[j], OTHER_COLOR, 0.12, _SPHERE_COARSE))
    dyn_surfs = []

    def draw(i):
        t = frame_t[i]
        k = _tick(log, t)
        ks = min(k, len(sensed) - 1) if len(sensed) else 0
        p = X[k, 0:3]
        b3 = X[k, 6:15].reshape(3, 3)[:, 2]
        q = p + 0.6 * b3
        traj.set_data_3d(X[: k + 1, 0], X[: k + 1, 1], X[: k + 1, 2])
        dot.set_data_3d([p[0]], [p[1]], [p[2]])
        thrust.set_data_3d([p[0], q[0]], [p[1], q[1]], [p[2], q[2]])
        ring.set_data_3d(p[0] + rs * np.cos(th), p[1] + rs * np.sin(th), np.full_like(th, p[2]))
        now = sensed[ks] if len(sensed) else np.zeros(N, bool)
        centers, exists = obstacle_positions(log, t_log[k])
        if dynamic:
            for srf in dyn_surfs:
                srf.remove()
            dyn_surfs.clear()
            for j in np.flatnonzero(exists & _inside(centers, radii, lo, hi)):
                dyn_surfs.append(_sphere(ax, centers[j], radii[j], SENSED_COLOR if now[j] else OTHER_COLOR,
                                         0.6 if now[j] else 0.2, _SPHERE_COARSE))
        else:
            for j, srf in enumerate(static_surfs):
                srf.set_facecolor(SENSED_COLOR if now[j] else OTHER_COLOR)
                srf.set_alpha(0.6 if now[j] else 0.12)
        # top view
        traj2.set_data(X[: k + 1, 0], X[: k + 1, 1])
        dot2.set_data([p[0]], [p[1]])
        head2.set_data([p[0], p[0] + 0.6 * b3[0]], [p[1], p[1] + 0.6 * b3[1]])
        sense2.center = (p[0], p[1])
        rz = _slice_radius(centers, radii, p[2])
        for j in range(N):
            col = SENSED_COLOR if now[j] else OTHER_COLOR
            vis = bool(exists[j])
            outline[j].set_visible(vis)
            outline[j].center = tuple(centers[j, :2])
            outline[j].set_radius(radii[j])
            outline[j].set_color(col)
            cut[j].set_visible(vis and rz[j] > 0)
            cut[j].center = tuple(centers[j, :2])
            cut[j].set_radius(max(rz[j], 1e-3))
            cut[j].set_color(col)
        ax2.set_xlim(p[0] - window, p[0] + window)
        ax2.set_ylim(p[1] - window, p[1] + window)
        st = int(status[min(k, len(status) - 1)]) if len(status) else 0
        clr = log["clearance"][min(k, len(log["clearance"]) - 1)] if len(log["clearance"]) else np.inf
        title.set_text(f"t = {t_log[k]:5.2f} s    sensed {int(now.sum())}    QP {STATUS_NAMES[st]}    "
                       f"clearance {clr:.2f} m" if np.isfinite(clr) else
                       f"t = {t_log[k]:5.2f} s    QP {STATUS_NAMES[st]}")

    writers = [(animation.PillowWriter(fps=fps), path)]
    if mp4 and animation.FFMpegWriter.isAvailable():
        writers.append((animation.FFMpegWriter(fps=fps), path.with_suffix(".mp4")))
    from contextlib import ExitStack

    with ExitStack() as stack:
        for w, pth in writers:
            stack.enter_context(w.saving(fig, str(pth), dpi))
        frames = range(n_frames)
        if progress:
            from tqdm import tqdm

            frames = tqdm(frames, desc=f"animation {path.name}", unit="frame", leave=False, delay=1.0)
        for i in frames:
            draw(i)
            for w, _ in writers:
                w.grab_frame()
    plt.close(fig)
    return [pth for _, pth in writers]


def write_all(log, out_dir, *, name="run", snapshot_times=None, F_max=50.0, M_max=0.038,
              animation_kw=None, animate_run=True, progress=False):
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
        "topview": topview(log, out / "topview.png", title=f"{name}: top view"),
    }
    if animate_run:
        files = animate(log, out / "animation.gif", **dict(dict(progress=progress), **(animation_kw or {})))
        paths["animation"] = files[0]
        if len(files) > 1:
            paths["animation_mp4"] = files[1]
    return paths
