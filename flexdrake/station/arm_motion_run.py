"""The arm-motion job (`sims/arm_motion.py`): its embedded scenario, run, pose-error metrics and plots.

`run(scenario)` drives the arm through the waypoints (or, with `extra.base_swing`, swings the base joint alone)
under the joint-space controller and compares flexdrake's and the rigid baseline's endpoint pose with the truth.
Nothing touches the tip (no probe, no table, no loads), so the true endpoint wrench is zero and any estimated
wrench is phantom: the summary reports it (|force| and |moment| of F_Cno_W) for both estimates. It writes the
outputs the script documents.
"""

from __future__ import annotations

import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from flexdrake.core.paper_study import rotation_angle_deg
from flexdrake.station.hybrid_force_run import initial_pose
from flexdrake.station.joint_space_run import (
    DEFAULT_GAIN_KEYS,
    build_joint_space_diagram,
    poses_from_log,
    rest_to_rest_trajectory,
    run_summary,
    save_run,
    simulate_run,
)
from flexdrake.station.run_support import (
    Readout,
    RecordingOverlay,
    RunOutputs,
    make_meshcat,
    run_record,
    scene_legend,
)
from flexdrake.station.scenario import Scenario

DEFAULT_SCENARIO = """
name: arm_motion
random_seed: 5
simulation_duration: 5.5
output_folder: out
arm:
  initial_flange_pose: {translation: [-0.45, -0.133, 0.45], rotation: !Rpy {deg: [90, 0, -90]}}
  q0: [0.0, -1.57, 1.57, 0.0, 1.57, 0.0]
link:
  file: package://flexdrake/links/paper_link.yaml
  probe_radius: null
gauges:
  white_noise_stddev: [1.0e-6]  # 1 µε
estimator:                      # the IMU at the clamp removes the link's inertial loads (inertia: none, without)
  {order: second, selfweight: model, sample_period: 0.001, axial_force_prior: 5.0, inertia: imu}
extra:
  motion_start: 0.5
  segment_time: 0.8
  motion_scale: 1.0
recording:                      # recording.html: from the front, above, the arm's whole swing in view
  camera_position: [-0.45, -1.75, 1.15]
  camera_target: [-0.95, 0.0, 0.4]
"""

# Joint offsets (rad) from the initial q of the waypoints after it; the last returns to the start. The tip swings
# about ±0.3 m in each direction and stays above z = 0.1 m.
WAYPOINT_OFFSETS = np.array(
    [
        [0.60, -0.20, 0.30, 0.10, 0.50, 0.80],
        [-0.45, 0.15, -0.25, -0.05, -0.45, -0.60],
        [0.15, -0.10, 0.20, 0.05, 0.25, 0.40],
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ]
)
ESTIMATES = ("flexdrake", "baseline")


def joint_trajectory(scenario: Scenario):
    """(trajectory, (t_start, t_end) of the motion) from the scenario's initial q and `extra`: the waypoints, or
    with a nonzero `base_swing` (rad) one rest-to-rest swing of the first (base) joint by that angle, scaled by
    `motion_scale`, in `segment_time` (a quintic: peak acceleration 5.77 × angle / segment_time²)."""
    q0, _ = initial_pose(scenario)
    start = scenario.extra.get("motion_start", 0.5)
    segment = scenario.extra.get("segment_time", 1.5)
    scale = scenario.extra.get("motion_scale", 1.0)
    swing = scenario.extra.get("base_swing", 0.0)
    if not segment > 0:
        raise ValueError(f"Scenario: extra.segment_time={segment!r}; expected a positive time (s)")
    if swing:
        offsets = np.zeros((1, q0.size))
        offsets[0, 0] = swing
    else:
        offsets = WAYPOINT_OFFSETS
    waypoints = np.vstack([q0, q0 + scale * offsets])
    times = start + segment * np.arange(len(waypoints))
    return rest_to_rest_trajectory(times, waypoints), (float(times[0]), float(times[-1]))


def pose_errors(log: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per estimate: position error (mm) and orientation error (deg) against the true endpoint pose, (T,) each:
    flexdrake's against the truth of its gauge instants (`X_WCn_true_at_gauges`: the plant state it was computed
    from), the baseline's (computed on demand) against the truth read at the same time."""
    out = {}
    for name, key, truth in (("flexdrake", "X_WCn_est", "X_WCn_true_at_gauges"),
                             ("baseline", "X_WCn_baseline", "X_WCn_true")):  # fmt: skip
        p_true, R_true = poses_from_log(log[truth] if truth in log else log["X_WCn_true"])
        p, R = poses_from_log(log[key])
        out[f"{name}_position_error_mm"] = 1e3 * np.linalg.norm(p - p_true, axis=1)
        out[f"{name}_orientation_error_deg"] = rotation_angle_deg(R, R_true)
    return out


def phantom_wrench(log: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per estimate: |force| (N) and |moment| (N·m) of its F_Cno_W, (T,) each; nothing touches the tip, so the true
    endpoint wrench is zero and all of it is phantom (the link's unmodelled inertial loads, noise, ringing)."""
    out = {}
    for name, key in (("flexdrake", "F_Cno_W_est"), ("baseline", "F_Cno_W_baseline")):
        F = log[key]  # [torque; force]
        out[f"{name}_phantom_force_N"] = np.linalg.norm(F[:, 3:], axis=1)
        out[f"{name}_phantom_moment_Nm"] = np.linalg.norm(F[:, :3], axis=1)
    return out


def metrics(log: dict[str, np.ndarray], errors: dict[str, np.ndarray], motion: tuple[float, float]) -> dict:
    """RMS and max errors of both estimates' pose, and RMS/max of their phantom wrench, over the whole run and while
    the arm moves (`errors` holds `pose_errors` and `phantom_wrench`)."""
    t = log["t"]
    windows = {"all": np.ones_like(t, dtype=bool), "moving": (t >= motion[0]) & (t <= motion[1])}
    out: dict = {}
    for name in ESTIMATES:
        out[name] = {}
        for window, mask in windows.items():
            if not mask.any():
                continue
            pos, ang = errors[f"{name}_position_error_mm"][mask], errors[f"{name}_orientation_error_deg"][mask]
            out[name][window] = {
                "position_rms_mm": float(np.sqrt(np.mean(pos**2))),
                "position_max_mm": float(pos.max()),
                "orientation_rms_deg": float(np.sqrt(np.mean(ang**2))),
                "orientation_max_deg": float(ang.max()),
            }
            force = errors[f"{name}_phantom_force_N"][mask]
            moment = errors[f"{name}_phantom_moment_Nm"][mask]
            out[name][window].update(
                phantom_force_rms_N=float(np.sqrt(np.mean(force**2))),
                phantom_force_max_N=float(force.max()),
                phantom_moment_rms_Nm=float(np.sqrt(np.mean(moment**2))),
            )
    out["valid_fraction"] = float(np.mean(log["valid"][:, 0] > 0.5))
    return out


def format_summary(summary: dict) -> str:
    rows = [
        ("RMS position error (mm)", "position_rms_mm", "{:.3f}"),
        ("max position error (mm)", "position_max_mm", "{:.3f}"),
        ("RMS orientation error (deg)", "orientation_rms_deg", "{:.4f}"),
        ("max orientation error (deg)", "orientation_max_deg", "{:.4f}"),
        ("RMS phantom |force| (N)", "phantom_force_rms_N", "{:.3f}"),
        ("max phantom |force| (N)", "phantom_force_max_N", "{:.3f}"),
        ("RMS phantom |moment| (N·m)", "phantom_moment_rms_Nm", "{:.3f}"),
    ]
    lines = [f"arm_motion [{summary['scenario']}]: endpoint pose X_WCn vs truth; wrench F_Cno_W vs zero (phantom)"]
    for window in ("all", "moving"):
        if window not in summary["flexdrake"]:
            continue
        lines.append(f"  {'(' + window + ')':34s}" + "".join(f"{name:>12s}" for name in ESTIMATES))
        for label, key, fmt in rows:
            values = "".join(f"{fmt.format(summary[name][window][key]):>12s}" for name in ESTIMATES)
            lines.append(f"  {label:34s}{values}")
    lines.append(f"  estimate valid {100 * summary['valid_fraction']:.1f} % of samples")
    lines.append("max |τ| / effort limit per joint: " + " ".join(f"{u:.2f}" for u in summary["effort_utilisation"]))
    lines.append(f"real-time factor {summary['real_time_factor']:.2f}; outputs: {summary['output_folder']}")
    return "\n".join(lines)


def plot(log: dict[str, np.ndarray], errors: dict[str, np.ndarray], motion: tuple[float, float], folder: Path) -> None:
    """tracking.png (pose errors of both estimates, joints) and endpoint.png (endpoint position, all three)."""
    t = log["t"]
    colors = {"flexdrake": "tab:green", "baseline": "tab:red"}
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for name in ESTIMATES:
        axes[0].plot(t, errors[f"{name}_position_error_mm"], color=colors[name], lw=0.8, label=name)
        axes[1].plot(t, errors[f"{name}_orientation_error_deg"], color=colors[name], lw=0.8, label=name)
    n = log["q_desired"].shape[1] // 2
    for j in range(n):
        line = axes[2].plot(t, log["arm_state"][:, j], lw=1.0, label=f"q{j + 1}")[0]
        axes[2].plot(t, log["q_desired"][:, j], color=line.get_color(), lw=0.8, ls=":")
    axes[0].set_ylabel("position error (mm)")
    axes[1].set_ylabel("orientation error (deg)")
    axes[2].set_ylabel("joints (rad); dotted: desired")
    axes[2].set_xlabel("time (s)")
    for ax in axes:
        ax.axvspan(*motion, color="0.95", zorder=0)
        ax.text(0.5 * sum(motion), 0.97, "arm moving", transform=ax.get_xaxis_transform(), ha="center", va="top",
                fontsize=8, color="0.4")  # fmt: skip
    axes[0].set_title("endpoint pose error vs truth: flexdrake (gauges + joints) and rigid-link baseline")
    axes[0].legend(fontsize=8)
    axes[2].legend(fontsize=7, ncol=6)
    fig.tight_layout()
    fig.savefig(folder / "tracking.png", dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for i, ax in enumerate(axes):
        ax.plot(t, 1e3 * log["X_WCn_true"][:, i], color="black", lw=2.0, label="true")
        ax.plot(t, 1e3 * log["X_WCn_est"][:, i], color=colors["flexdrake"], lw=0.8, label="flexdrake")
        ax.plot(t, 1e3 * log["X_WCn_baseline"][:, i], color=colors["baseline"], lw=0.8, ls="--", label="baseline")
        ax.set_ylabel(f"endpoint {'xyz'[i]} (mm)")
        ax.axvspan(*motion, color="0.95", zorder=0)
        ax.text(0.5 * sum(motion), 0.97, "arm moving", transform=ax.get_xaxis_transform(), ha="center", va="top",
                fontsize=8, color="0.4")  # fmt: skip
    axes[0].legend(fontsize=8)
    axes[0].set_title("endpoint position in the world")
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(folder / "endpoint.png", dpi=110)
    plt.close(fig)


def recording_overlay(
    scenario: Scenario, log: dict[str, np.ndarray], errors: dict[str, np.ndarray], motion: tuple[float, float]
) -> RecordingOverlay:
    """The recording's panels: the endpoint position error of both estimates as the arm moves."""
    t = log["t"]
    return RecordingOverlay(
        title=f"flexdrake · {scenario.name} · the endpoint pose while the arm moves",
        legend=scene_legend(scenario),
        readouts=[
            Readout(f"{name} endpoint position error", t, errors[f"{name}_position_error_mm"], "mm")
            for name in ESTIMATES
        ],
        phases=[
            (0.0, "at rest"),
            (
                motion[0],
                "moving: the base joint swings"
                if scenario.extra.get("base_swing", 0.0)
                else "moving: six joints through four waypoints",
            ),
            (motion[1], "stopped: the link's swing decays"),
        ],
        notes=[
            "The arrow is the estimated force on the link's tip: nothing touches it, so all of it is phantom"
            + (
                " (the link's own inertia while the arm accelerates)."
                if scenario.estimator.inertia == "none"
                else f" (inertial loads compensated: inertia {scenario.estimator.inertia})."
            )
        ],
        highlight_time=0.5 * (motion[0] + motion[1]),
    )


def run(
    scenario: Scenario,
    *,
    quiet: bool = False,
    record: bool = True,
    live: bool = False,
    argv: list[str] | None = None,
    plots: bool = True,
) -> dict:
    """Simulates, evaluates, plots (unless not `plots`: a sweep reads only the summary) and writes
    `scenario.output_dir()` atomically; returns the summary."""
    started = time.perf_counter()
    trajectory, motion = joint_trajectory(scenario)
    with RunOutputs(scenario.output_dir()) as folder:
        meshcat = make_meshcat(live=live) if record else None
        start = time.perf_counter()
        job = build_joint_space_diagram(scenario, trajectory, meshcat=meshcat)
        log, rtf = simulate_run(job, scenario, meshcat=meshcat, quiet=quiet, live=live)
        errors = {**pose_errors(log), **phantom_wrench(log)}
        summary = metrics(log, errors, motion)
        summary.update(run_summary(job, scenario, log, rtf, start), motion_window_s=list(motion))
        if plots:
            plot(log, errors, motion, folder)
        save_run(
            folder,
            meshcat,
            {**log, **errors},
            summary,
            scenario=scenario,
            record=run_record(scenario, started=started, argv=argv),
            overlay=recording_overlay(scenario, log, errors, motion),
        )
    summary["output_folder"] = str(Path(scenario.output_dir()).resolve())
    return summary


EXTRA_KEYS = (*DEFAULT_GAIN_KEYS, "base_swing")
"""The `extra` keys `run` reads beyond those of `DEFAULT_SCENARIO` (the joint-space controller's gains)."""
report = format_summary
"""The text the command line prints of a summary."""
