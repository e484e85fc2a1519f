"""Plots of the sims (matplotlib, Agg backend): each function writes PNG files into a folder.

matplotlib is imported by the plotting function itself (0.2 s), not by this module: a run that writes no plots
(a sweep's) never loads it.

Every figure has a title, units on every axis and the schedule's phases shaded and named; where errors are small
against the signals (0.01 N against 10 N), a zoomed panel beside the full view shows them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flexdrake.station.contact_tasks import IMPACT_WINDOW, contact_arrays

COLORS = {"flexdrake": "tab:green", "baseline": "tab:red", "truth": "black", "setpoint": "tab:gray"}
LABELS = {"flexdrake": "flexdrake (gauges)", "baseline": "baseline (wrist F/T, rigid link)"}


def phase_spans(ax, phases: list[tuple[float, str]], end: float, *, labels: bool = True) -> None:
    """Shades every other phase of `phases` ((start, description), in order; the runs' phases end at `end`) and,
    with `labels`, writes each phase's name (the description up to ':') at the top of the axes, turned upright
    where the phase is too short for the name."""
    if not phases:
        return
    starts = [start for start, _ in phases] + [end]
    lo, hi = ax.get_xlim()
    width = max(hi - lo, 1e-9)
    for k, (start, text) in enumerate(phases):
        stop = starts[k + 1]
        if stop <= start:
            continue
        if k % 2 == 1:
            ax.axvspan(start, stop, color="0.93", zorder=0, lw=0)
        if not labels:
            continue
        name = text.split(":")[0]
        narrow = (stop - start) / width < 0.012 * (len(name) + 2)
        ax.text(
            0.5 * (start + stop),
            0.98,
            name,
            transform=ax.get_xaxis_transform(),
            ha="center",
            va="top",
            fontsize=7.5 if narrow else 8.5,
            rotation=90 if narrow else 0,
            color="0.35",
            clip_on=True,
        )
    ax.set_xlim(lo, hi)


def _robust_limit(values: np.ndarray, floor: float) -> float:
    """A symmetric y limit that shows the bulk of `values` (the 99.5th percentile of |values|, with a margin)."""
    values = np.abs(values[np.isfinite(values)])
    if values.size == 0:
        return floor
    return max(floor, 1.25 * float(np.percentile(values, 99.5)))


def plot_hybrid_force(
    scenario, logs: dict[str, dict], folder: Path, *, phases: list[tuple[float, str]] | None = None
) -> None:
    """force.png (per run: the normal force in full beside a zoom on its errors while sliding, the window of the
    summary's force metrics) and tracking.png (the true tip's tangential error, its height, and the pose
    estimate's error)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    phases = phases if phases is not None else [(0.0, "run")]
    force = scenario.extra.get("force_setpoint", 10.0)
    sched = scenario.schedule
    names = [p.name for p in sched.phases]
    # The zoom: the slide, where the summary's force metrics are taken; without a slide (the test bench's other
    # tasks), from the end of the impact window after the first contact to the release.
    k_slide = names.index("slide") if "slide" in names else None
    t_steady = sched.phase_start(k_slide) if k_slide is not None else 0.0
    t_let_go = sched.phase_start(k_slide + 1) if k_slide is not None else sched.duration
    if k_slide is None and "release" in names:
        t_let_go = sched.phase_start(names.index("release"))

    fig, axes = plt.subplots(
        len(logs), 2, figsize=(13, 3.9 * len(logs)), squeeze=False, gridspec_kw={"width_ratios": [1.45, 1.0]}
    )
    for row, (name, log) in enumerate(logs.items()):
        t = log["t"]
        end = float(t[-1])
        # Along the true surface normal at the tip (world z on a level table).
        along = contact_arrays(scenario, log)
        commanded, true, estimate = along["commanded"], along["normal"], along["estimate"]
        if k_slide is None and np.any(along["contact"]):
            t_steady = float(t[np.argmax(along["contact"])]) + IMPACT_WINDOW
        ax = axes[row, 0]
        ax.plot(t, commanded, color=COLORS["setpoint"], ls="--", lw=1.2, label="commanded")
        ax.plot(t, true, color=COLORS["truth"], lw=1.2, label="true contact force")
        ax.plot(t, estimate, color=COLORS[name], lw=0.8, alpha=0.85, label=f"estimate: {LABELS[name]}")
        ax.set_xlim(0.0, end)
        top = max(1.3 * force, 1.1 * float(np.nanmax(true)) if true.size else 0.0)
        ax.set_ylim(-0.12 * top, top)
        phase_spans(ax, phases, end)
        contact = np.nonzero(log["in_contact"][:, 0] > 0.5)[0]
        if contact.size:
            k = int(contact[0])
            window = (t >= t[k]) & (t < t[k] + 0.1)
            peak = float(np.max(true[window]))
            ax.annotate(
                f"touch-down: impact,\n{peak:.1f} N for ~10 ms",
                xy=(t[k], peak),
                xytext=(t[k] + 0.06 * end, 0.62 * top),
                fontsize=8,
                arrowprops={"arrowstyle": "->", "color": "0.3", "lw": 0.8},
            )
        ax.set_ylabel("normal force on the probe (N)")
        ax.set_xlabel("time (s)")
        ax.set_title(f"{LABELS[name]} in the loop: normal force", fontsize=10)
        ax.legend(loc="center right", fontsize=8)

        zoom = axes[row, 1]
        steady = (t >= t_steady) & (t < t_let_go)
        if np.any(steady):
            tracking = true - commanded
            estimation = estimate - true
            rms_tracking = float(np.sqrt(np.mean(tracking[steady] ** 2)))
            rms_estimation = float(np.sqrt(np.mean(estimation[steady] ** 2)))
            zoom.plot(t[steady], estimation[steady], color=COLORS[name], lw=0.6, alpha=0.8,
                      label=f"estimate − true (RMS {rms_estimation:.3f} N)")  # fmt: skip
            zoom.plot(t[steady], tracking[steady], color=COLORS["truth"], lw=0.9,
                      label=f"true − commanded (RMS {rms_tracking:.3f} N)")  # fmt: skip
            zoom.axhline(0.0, color="0.5", lw=0.6)
            limit = _robust_limit(np.concatenate([tracking[steady], estimation[steady]]), 0.01)
            zoom.set_xlim(t_steady, min(t_let_go, end))
            zoom.set_ylim(-limit, limit)
            zoom.legend(loc="lower left", fontsize=8)
        else:
            zoom.text(0.5, 0.5, "the run ends before the force is steady", ha="center", va="center",
                      transform=zoom.transAxes, color="0.4")  # fmt: skip
        zoom.set_ylabel("force error (N)")
        zoom.set_xlabel("time (s)")
        zoom.set_title(
            f"zoom: the force errors {'while sliding' if k_slide is not None else 'while pressing'} (note the scale)",
            fontsize=10,
        )
    fig.suptitle(
        f"{scenario.name}: the force pressing the probe onto the surface (along its normal), "
        + " and ".join(f"{LABELS[name]}'s estimates" for name in logs)
        + " in the loop",
        fontsize=11,
    )
    fig.text(
        0.01,
        0.005,
        "Transients. Touch-down: the probe's impact rings the arm and the link for ~10 ms; the estimators are static "
        "(they read the strains, or the wrist, as loads at rest), so they miss its inertial part and show the "
        "ringing instead.\nStart: the link is at rest, sagging under its own weight; the baseline, which takes the "
        "link as straight, believes its tip 2.5 mm higher than it is and moves down (its wrist reads the arm's "
        "inertia, < 1 N).\nLift: the force setpoint ramps to 0 first (release), then the arm lifts: no spike.",
        fontsize=7.5,
        color="0.3",
        wrap=True,
    )
    fig.tight_layout(rect=(0, 0.06, 1, 0.97))
    fig.savefig(folder / "force.png", dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(3, 1, figsize=(10, 8.2), sharex=True)
    end = max(float(log["t"][-1]) for log in logs.values())
    for name, log in logs.items():
        t = log["t"]
        tangential = 1e3 * np.linalg.norm(log["X_WCn_true"][:, :2] - log["X_WT_desired"][:, :2], axis=1)
        axes[0].plot(t, tangential, color=COLORS[name], lw=0.9, label=LABELS[name])
        axes[1].plot(t, 1e3 * log["X_WCn_true"][:, 2], color=COLORS[name], lw=1.2, label=f"{name}: true tip")
        axes[1].plot(t, 1e3 * log["X_WCn_est"][:, 2], color=COLORS[name], ls=":", lw=1.2,
                     label=f"{name}: estimated tip")  # fmt: skip
        truth = log["X_WCn_true_at_gauges"] if "X_WCn_true_at_gauges" in log else log["X_WCn_true"]
        error = 1e3 * np.linalg.norm(log["X_WCn_est"][:, :3] - truth[:, :3], axis=1)
        axes[2].semilogy(t, np.maximum(error, 1e-3), color=COLORS[name], lw=0.9, label=LABELS[name])
    if scenario.table.enabled:
        z_contact = scenario.table.X_WT.GetDeterministicValue().translation()[2] + (scenario.link.probe_radius or 0)
        axes[1].axhline(1e3 * z_contact, color="0.55", lw=0.8, ls="--", label="tip height touching the table")
    axes[0].set_ylabel("tangential error (mm)\ntrue tip − desired")
    axes[1].set_ylabel("tip height z (mm)")
    axes[2].set_ylabel("tip position error (mm, log)\n|estimated − true|")
    axes[2].set_xlabel("time (s)")
    axes[0].set_title("where the true tip is against where it should be (x, y)", fontsize=10)
    axes[1].set_title("tip height: true and as each run estimates it", fontsize=10)
    axes[2].set_title("the pose estimate's error (the baseline cannot see the link bend)", fontsize=10)
    axes[2].set_ylim(1e-3, 1e3)  # room above the curves for the legend
    for ax, where in zip(axes, ("center left", "center", "upper center"), strict=True):
        ax.set_xlim(0.0, end)
        phase_spans(ax, phases, end)
        ax.legend(fontsize=8, loc=where)
    fig.suptitle(f"{scenario.name}: tracking of the probe tip", fontsize=11)
    fig.tight_layout()
    fig.savefig(folder / "tracking.png", dpi=110)
    plt.close(fig)
