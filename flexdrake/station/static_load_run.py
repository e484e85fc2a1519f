"""The paper's static experiment (`sims/static_load.py`): its embedded scenario, run, analysis, tables and plots.

`run(scenario)` simulates the arm holding the link while the scenario's weights hang in turn, recomputes both
self-weight modes ("tare", "model") from the logged strains, and writes the outputs the script documents.
"""

from __future__ import annotations

import dataclasses as dc
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from flexdrake.core import paper
from flexdrake.core.estimator import LinkEstimate, LinkEstimator
from flexdrake.core.spatial import cross, rotate_wrench, so3_log, wrench_to_paper_order
from flexdrake.station.hybrid_force_run import initial_pose
from flexdrake.station.joint_space_run import (
    DEFAULT_GAIN_KEYS,
    build_joint_space_diagram,
    gravity_W,
    hold_trajectory,
    poses_from_log,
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
name: static_load
random_seed: 11
simulation_duration: 10.5
output_folder: out
arm:
  initial_flange_pose: {translation: [-0.4216, 0.1918, 0.45], rotation: !Rpy {deg: [90, 0, -90]}}
  q0: [-0.9, -1.666, 1.757, -0.092, 0.67, 0.0]
link:
  file: package://flexdrake/links/paper_link.yaml
  probe_radius: null
gauges:
  white_noise_stddev: [1.0e-6]  # 1 µε, a realistic bridge + amplifier
estimator: {order: second, selfweight: model, sample_period: 0.001, axial_force_prior: null, inertia: none}
loads:
  - {mass: 1.357, start: 2.0, end: 5.5, ramp: 0.3}
  - {mass: 2.273, start: 7.0, end: 10.5, ramp: 0.3}
extra:
  settle_time: 1.5
  tare_time: 0.5
recording:                      # recording.html: in front of the link, the weight hanging on its bar in view
  camera_position: [-0.9, -1.55, 0.85]
  camera_target: [-1.25, -0.1, 0.35]
  force_scale: 0.015            # m per N: the 22 N weight's arrow is 33 cm
"""

MODES = ("tare", "model")
COMPONENTS = ("F_x", "F_y", "F_z", "M_x", "M_y", "M_z")  # the paper's order
ERROR_COMPONENTS = {"F_y": 1, "M_x": 3, "M_z": 5}  # Table 3's columns, as indices in the paper's order
PAPER_TABLES = (paper.PAPER_TABLE1_F_C0, paper.PAPER_TABLE2_F_C0)
# The paper's estimated rows (Tables 1-2), [F_x, F_y, F_z, M_x, M_y, M_z]; not in flexdrake.core.paper, which holds
# only what the simulation needs as input or target.
PAPER_nF_n = (
    np.array([1.17, -12.48, -1.20, -8.28, -0.30, -1.21]),
    np.array([2.64, -20.48, -2.21, -13.75, -0.85, -2.16]),
)
PAPER_0F_n = (
    np.array([-0.54, -13.55, -0.40, -8.28, 0.28, -1.19]),
    np.array([-0.54, -22.04, -0.55, -13.72, 0.32, -2.02]),
)
# Fig. 5 (1.357 kg): p_y (mm), θ_x, θ_y (deg) as read from the paper's text (p_x, p_z are not reproducible,
# docs/math.md section 4, item 11).
PAPER_FIG5 = {"p_y_mm": 25.0, "theta_x_deg": 1.25, "theta_y_deg": 0.08}


def applied_wrench(log: dict[str, np.ndarray], g_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The true wrench of the hanging weight on the link at the true endpoint, [torque; force], in {C0} and {Cn}.

    f = m(t)·g at the hanging point B (fixed in {Cn} at `paper.p_CnoB_Cn`, as `flexdrake.sim.loads.HangingWeights`
    applies it), moment about the true endpoint Cno.
    """
    _, R_WCn = poses_from_log(log["X_WCn_true"])
    _, R_WC0 = poses_from_log(log["X_WC0"])
    f_W = log["load_mass"][:, :1] * g_W[None, :]
    p_CnoB_W = R_WCn @ paper.p_CnoB_Cn
    F_W = np.concatenate([cross(p_CnoB_W, f_W), f_W], axis=1)
    return rotate_wrench(np.swapaxes(R_WC0, 1, 2), F_W), rotate_wrench(np.swapaxes(R_WCn, 1, 2), F_W)


def windows(scenario: Scenario) -> list[dict[str, tuple[float, float]]]:
    """Per weight: the tare window (unloaded, just before it) and the loaded averaging window (s)."""
    settle = scenario.extra.get("settle_time", 1.5)
    tare = scenario.extra.get("tare_time", 0.5)
    return [
        {"tare": (step.start - tare, step.start), "loaded": (step.start + step.ramp + settle, step.end)}
        for step in scenario.loads
    ]


def estimate_offline(
    scenario: Scenario,
    log: dict[str, np.ndarray],
    mode: str,
    *,
    tare: np.ndarray | None = None,
) -> LinkEstimate:
    """flexdrake's estimate from the logged noisy strains, with self-weight handling `mode`: "tare" (needs `tare`,
    the unloaded strains (N_e, 3)) or "model" (gravity in {C0} as the live estimator had it, the logged
    `gravity_C0`)."""
    link = scenario.link.load_params()
    # the live settings; no clamp motion offline (the static test holds the arm still)
    est = LinkEstimator.from_config(link, dc.replace(scenario.estimator, selfweight=mode, inertia="none"))
    strains = log["strains"].reshape(-1, link.num_stations, 3)
    if mode == "tare":
        return est.estimate(strains, tare_strains=tare)
    return est.estimate(strains, gravity_C0=log["gravity_C0"])


def analyse(scenario: Scenario, log: dict[str, np.ndarray], g_W: np.ndarray) -> tuple[dict, dict[str, np.ndarray]]:
    """(summary of the loads, derived arrays for the log and plots): Tables 1-3 and Fig. 5's numbers from the log.

    Both estimates are recomputed from the logged noisy strains, so they see the same samples ("model" reproduces
    the station's live estimate `F_Cno_C0_est` to rounding; the tests check it).
    """
    t = log["t"]
    link = scenario.link.load_params()
    F_a_C0, F_a_Cn = applied_wrench(log, g_W)
    derived: dict[str, np.ndarray] = {"F_a_C0": F_a_C0, "F_a_Cn": F_a_Cn}
    model = estimate_offline(scenario, log, "model")
    derived["F_Cno_C0_model"], derived["F_Cno_Cn_model"] = model.F_Cno_C0, model.F_Cno_Cn
    derived["F_Cno_C0_tare"] = np.full_like(F_a_C0, np.nan)
    derived["F_Cno_Cn_tare"] = np.full_like(F_a_C0, np.nan)
    # True endpoint pose in {C0}.
    p_WC0, R_WC0 = poses_from_log(log["X_WC0"])
    p_WCn, R_WCn = poses_from_log(log["X_WCn_true"])
    R_C0W = np.swapaxes(R_WC0, 1, 2)
    derived["p_C0Cn_true"] = np.einsum("tij,tj->ti", R_C0W, p_WCn - p_WC0)
    derived["R_C0Cn_true"] = R_C0W @ R_WCn
    derived["p_C0Cn_est"], derived["R_C0Cn_est"] = poses_from_log(log["X_C0Cn_est"])

    loads = []
    for step, win in zip(scenario.loads, windows(scenario), strict=True):
        tare_mask = (t >= win["tare"][0]) & (t < win["tare"][1])
        loaded = (t >= win["loaded"][0]) & (t < win["loaded"][1])
        entry: dict = {
            "mass_kg": step.mass,
            "tare_window_s": list(win["tare"]),
            "loaded_window_s": list(win["loaded"]),
            "covered": bool(tare_mask.sum() > 10 and loaded.sum() > 10),
        }
        j = _paper_index(step.mass)
        if j is not None:
            entry["paper"] = {
                "table": j + 1,
                "0F_a": PAPER_TABLES[j],
                "nF_n": PAPER_nF_n[j],
                "0F_n": PAPER_0F_n[j],
                "abs_rel_error_pct": dict(zip(ERROR_COMPONENTS, paper.PAPER_TABLE3_ERRORS[j], strict=True)),
            }
        if not entry["covered"]:
            loads.append(entry)
            continue
        tare_strains = log["strains"][tare_mask].reshape(-1, link.num_stations, 3).mean(axis=0)
        tare = estimate_offline(scenario, {**log, "strains": log["strains"][loaded]}, "tare", tare=tare_strains)
        derived["F_Cno_C0_tare"][loaded], derived["F_Cno_Cn_tare"][loaded] = tare.F_Cno_C0, tare.F_Cno_Cn
        actual = wrench_to_paper_order(F_a_C0[loaded].mean(axis=0))
        entry["0F_a"] = actual
        entry["nF_a"] = wrench_to_paper_order(F_a_Cn[loaded].mean(axis=0))
        entry["estimates"] = {}
        for mode in MODES:
            F_C0 = derived[f"F_Cno_C0_{mode}"][loaded]
            F_Cn = derived[f"F_Cno_Cn_{mode}"][loaded]
            # Averages over the valid samples (invalid ones are NaN: e.g. the consistency test's false alarms).
            detected = wrench_to_paper_order(np.nanmean(F_C0, axis=0))
            entry["estimates"][mode] = {
                "nF_n": wrench_to_paper_order(np.nanmean(F_Cn, axis=0)),
                "0F_n": detected,
                "0F_n_sample_std": wrench_to_paper_order(np.nanstd(F_C0, axis=0)),
                "valid_fraction": float(np.mean(np.isfinite(F_C0[:, 0]))),
                "rel_error_pct": {
                    name: 100.0 * (actual[i] - detected[i]) / actual[i] for name, i in ERROR_COMPONENTS.items()
                },
            }
        # Fig. 5: the endpoint's response to the weight (loaded minus unloaded), true and estimated.
        response = {}
        for which in ("true", "est"):
            p, R = derived[f"p_C0Cn_{which}"], derived[f"R_C0Cn_{which}"]
            dp = 1e3 * (p[loaded].mean(axis=0) - p[tare_mask].mean(axis=0))
            dtheta = np.degrees(_small_angles(R[tare_mask].mean(axis=0), R[loaded].mean(axis=0)))
            response[which] = {"p_mm": dp, "theta_deg": dtheta}
        entry["endpoint_response"] = response
        loads.append(entry)
    return {"loads": loads}, derived


def _paper_index(mass: float) -> int | None:
    """Which of the paper's weights (and tables) `mass` (kg) is, or None."""
    matches = [j for j, m in enumerate(paper.PAPER_MASSES) if abs(m - mass) < 1e-9]
    return matches[0] if matches else None


def _small_angles(R_0: np.ndarray, R_1: np.ndarray) -> np.ndarray:
    """Rotation vector (rad) of R_1 relative to R_0 (averaged rotation matrices, re-orthonormalised), expressed in
    the base frame: log(R_1 R_0ᵀ); R_1 may be a batch (T, 3, 3)."""

    def orthonormal(R: np.ndarray) -> np.ndarray:
        U, _, Vt = np.linalg.svd(R)
        return U @ Vt

    return so3_log(orthonormal(R_1) @ orthonormal(R_0).T)


def below_paper(summary: dict) -> dict[str, bool | None]:
    """Per mode: whether every |e_r| of every covered weight is below the paper's Table 3 value."""
    out: dict[str, bool | None] = {}
    for mode in MODES:
        checks = [
            abs(entry["estimates"][mode]["rel_error_pct"][name]) < entry["paper"]["abs_rel_error_pct"][name]
            for entry in summary["loads"]
            if entry["covered"] and "paper" in entry
            for name in ERROR_COMPONENTS
        ]
        out[mode] = all(checks) if checks else None
    return out


def format_tables(summary: dict) -> str:
    """The paper's Tables 1-3 beside ours."""

    def row(label: str, values) -> str:
        return f"  {label:28s}" + "".join(f"{v:9.2f}" for v in values)

    noise = summary["gauge_white_noise_stddev"]
    lines = [
        f"static_load [{summary['scenario']}]: gauge white noise {noise} strain; means over the loaded windows",
        "Notation (the paper's): F = [F_x, F_y, F_z, M_x, M_y, M_z] is the wrench of the weight on the link at its",
        "endpoint (moment about the endpoint). The leading 0 or n is the frame it is expressed in: 0 = {C0}, at the",
        "link's clamped base; n = {Cn}, at its endpoint. The subscript is what it is: _a = actual (the applied",
        "wrench: simulation truth), _n = the estimate from the gauges. So 0F_a: applied, in {C0}; nF_n: estimated,",
        "in {Cn}; 'paper' rows are the paper's Tables 1-2, 'ours' this run ('tare', 'model': two ways of removing",
        "the link's own weight).",
    ]
    for k, entry in enumerate(summary["loads"]):
        table = f"Table {entry['paper']['table']}" if "paper" in entry else f"Weight {k + 1} (not in the paper)"
        lines.append(f"{table}: endpoint force under load {entry['mass_kg']} kg (N, N·m)")
        lines.append(f"  {'':28s}" + "".join(f"{c:>9s}" for c in COMPONENTS))
        if not entry["covered"]:
            lines.append("  (the run does not cover this weight's windows)")
            continue
        p = entry.get("paper")
        if p is not None:
            lines.append(row("paper 0F_a", p["0F_a"]))
        lines.append(row("ours  0F_a (applied, truth)", entry["0F_a"]))
        lines.append(row("ours  nF_a (applied, truth)", entry["nF_a"]))
        for frame in ("nF_n", "0F_n"):
            if p is not None:
                lines.append(row(f"paper {frame}", p[frame]))
            for mode in MODES:
                lines.append(row(f"ours  {frame} ({mode})", entry["estimates"][mode][frame]))
    lines.append("Table 3: |relative error| of 0F_n vs 0F_a (%)")
    lines.append(f"  {'':28s}" + "".join(f"{c:>9s}" for c in ERROR_COMPONENTS))
    for entry in summary["loads"]:
        if not entry["covered"]:
            continue
        if "paper" in entry:
            lines.append(row(f"{entry['mass_kg']} kg paper", entry["paper"]["abs_rel_error_pct"].values()))
        for mode in MODES:
            errors = entry["estimates"][mode]["rel_error_pct"].values()
            lines.append(f"  {entry['mass_kg']} kg ours ({mode})".ljust(30) + "".join(f"{abs(e):9.3f}" for e in errors))
    for mode, ok in summary["below_paper_table3"].items():
        lines.append(f"  ours ({mode}) below the paper's Table 3 everywhere: {ok}")
    first = next((e for e in summary["loads"] if e["covered"]), None)
    if first is not None:
        lines.append(f"Fig. 5 ({first['mass_kg']} kg): endpoint response, loaded minus unloaded, in {{C0}}")
        for which in ("true", "est"):
            r = first["endpoint_response"][which]
            lines.append(
                f"  {which:5s} p = [{', '.join(f'{v:7.2f}' for v in r['p_mm'])}] mm   "
                f"θ = [{', '.join(f'{v:6.3f}' for v in r['theta_deg'])}] deg"
            )
        if _paper_index(first["mass_kg"]) == 0:
            lines.append(
                f"  paper |p_y| ≈ {PAPER_FIG5['p_y_mm']} mm, |θ_x| ≈ {PAPER_FIG5['theta_x_deg']}°, "
                f"|θ_y| ≈ {PAPER_FIG5['theta_y_deg']}° (magnitudes read from the text)"
            )
    lines.append("max |τ| / effort limit per joint: " + " ".join(f"{u:.2f}" for u in summary["effort_utilisation"]))
    lines.append(f"real-time factor {summary['real_time_factor']:.2f}; outputs: {summary['output_folder']}")
    return "\n".join(lines)


def plot(scenario: Scenario, log: dict[str, np.ndarray], derived: dict[str, np.ndarray], folder: Path) -> None:
    """fig5_endpoint_response.png, fig6_nFn.png, fig7_0Fn.png (estimated vs true)."""
    t = log["t"]
    tare = windows(scenario)[0]["tare"]
    unloaded = (t >= tare[0]) & (t < tare[1])  # the reference of Fig. 5: before the first weight
    if not np.any(unloaded):
        unloaded = t <= t[0]

    def shade(ax) -> None:
        """Each weight's time on the bar, shaded and named at the top of the axes."""
        for step in scenario.loads:
            ax.axvspan(step.start, step.end + step.ramp, color="0.93", zorder=0)
            ax.text(0.5 * (step.start + step.end), 0.97, f"{step.mass:g} kg on", transform=ax.get_xaxis_transform(),
                    ha="center", va="top", fontsize=7.5, color="0.4", clip_on=True)  # fmt: skip

    fig, axes = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
    labels = ("p_x (mm)", "p_y (mm)", "p_z (mm)", "θ_x (deg)", "θ_y (deg)", "θ_z (deg)")
    for which, style in (("true", {"color": "black", "lw": 2.0}), ("est", {"color": "tab:green", "lw": 0.6})):
        p, R = derived[f"p_C0Cn_{which}"], derived[f"R_C0Cn_{which}"]
        dp = 1e3 * (p - p[unloaded].mean(axis=0))
        dtheta = np.degrees(_small_angles(R[unloaded].mean(axis=0), R))
        name = "true" if which == "true" else "flexdrake (gauges)"
        for i, ax in enumerate(axes.flat):
            ax.plot(t, (dp if i < 3 else dtheta)[:, i % 3], label=name, **style)
    for ax, label in zip(axes.flat, labels, strict=True):
        shade(ax)
        ax.set_ylabel(label)
    for ax in axes[1]:
        ax.set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Fig. 5 analogue: endpoint position and orientation in {C0}, change from unloaded")
    fig.tight_layout()
    fig.savefig(folder / "fig5_endpoint_response.png", dpi=110)
    plt.close(fig)

    for frame, number, title in (
        ("Cn", 6, "nF_n: endpoint wrench in {Cn}"),
        ("C0", 7, "0F_n: endpoint wrench in {C0}"),
    ):
        fig, axes = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
        curves = (
            (derived[f"F_a_{frame}"], "applied (truth)", {"color": "black", "lw": 2.0}),
            (log[f"F_Cno_{frame}_est"], "flexdrake live (model)", {"color": "tab:green", "lw": 0.5, "alpha": 0.8}),
            (derived[f"F_Cno_{frame}_tare"], "tare (offline)", {"color": "tab:blue", "lw": 0.5, "alpha": 0.8}),
        )
        for data, name, style in curves:
            paper_order = wrench_to_paper_order(data)
            for i, ax in enumerate(axes.flat):
                ax.plot(t, paper_order[:, i], label=name, **style)
        for i, ax in enumerate(axes.flat):
            shade(ax)
            ax.set_ylabel(f"{COMPONENTS[i]} ({'N' if i < 3 else 'N·m'})" + (", poorly observed" if i == 0 else ""))
            truth = wrench_to_paper_order(derived[f"F_a_{frame}"])[:, i]
            lo, hi = min(truth.min(), 0.0), max(truth.max(), 0.0)
            # F_x, the axial force, is poorly observable from bending and torsion gauges (noisy, as in the
            # paper, and much more so on the straight unloaded link): its axis is clipped.
            pad = 40.0 if i == 0 else 0.15 * max(hi - lo, 0.5)
            ax.set_ylim(lo - pad, hi + pad)
        for ax in axes[1]:
            ax.set_xlabel("time (s)")
        axes[0, 1].legend(fontsize=8)
        fig.suptitle(f"Fig. {number} analogue: {title}, estimated vs applied")
        fig.tight_layout()
        fig.savefig(folder / f"fig{number}_{'nFn' if frame == 'Cn' else '0Fn'}.png", dpi=110)
        plt.close(fig)


def recording_overlay(scenario: Scenario, log: dict[str, np.ndarray], g_W: np.ndarray) -> RecordingOverlay:
    """The recording's panels: the hanging mass, and the vertical force on the link, estimated and applied."""
    t = log["t"]
    phases = [(0.0, "unloaded: the link sags under its own weight")]
    for step in scenario.loads:
        phases.append((step.start, f"hanging {step.mass:g} kg (on in {step.ramp:g} s)"))
        phases.append((step.end, "unloaded"))
    first = scenario.loads[0]
    return RecordingOverlay(
        title=f"flexdrake · {scenario.name} · the paper's static test",
        legend=scene_legend(scenario),
        readouts=[
            Readout("hanging mass", t, log["load_mass"][:, 0], "kg", digits=3),
            Readout("flexdrake estimate of the vertical force on the tip", t, log["F_Cno_W_est"][:, 5], "N"),
            Readout("applied by the weight (truth, m·g)", t, log["load_mass"][:, 0] * g_W[2], "N"),
        ],
        phases=phases,
        notes=["The arrow is the estimated force on the link's tip: the weight, pulling down through its bar."],
        highlight_time=0.5 * (first.start + first.ramp + first.end),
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
    """Simulates, analyses, plots (unless not `plots`: a sweep reads only the summary) and writes
    `scenario.output_dir()` atomically; returns the summary."""
    if not scenario.loads:
        raise ValueError(f"static_load: scenario {scenario.name!r} hangs no weights (scenario.loads is empty)")
    started = time.perf_counter()
    with RunOutputs(scenario.output_dir()) as folder:
        meshcat = make_meshcat(live=live) if record else None
        q0, _ = initial_pose(scenario)
        start = time.perf_counter()
        job = build_joint_space_diagram(scenario, hold_trajectory(q0), meshcat=meshcat)
        log, rtf = simulate_run(job, scenario, meshcat=meshcat, quiet=quiet, live=live)
        summary, derived = analyse(scenario, log, gravity_W(job))
        summary.update(
            run_summary(job, scenario, log, rtf, start),
            gauge_white_noise_stddev=scenario.gauges.white_noise_stddev,
            estimator_order=scenario.estimator.order,
        )
        summary["below_paper_table3"] = below_paper(summary)
        if plots:
            plot(scenario, log, derived, folder)
        save_run(
            folder,
            meshcat,
            {**log, **derived},
            summary,
            scenario=scenario,
            record=run_record(scenario, started=started, argv=argv),
            overlay=recording_overlay(scenario, log, gravity_W(job)),
        )
    summary["output_folder"] = str(Path(scenario.output_dir()).resolve())
    return summary


EXTRA_KEYS = DEFAULT_GAIN_KEYS
"""The `extra` keys `run` reads beyond those of `DEFAULT_SCENARIO` (the joint-space controller's gains)."""
report = format_tables
"""The text the command line prints of a summary."""
