"""Contact tasks on the station's surface: their schedules (slide, touchdown, force ramp and step, pivot) and the
metrics every contact task is scored by (the test bench's, `flexdrake.station.suite`).

The surface is the scenario's `table`: a box (flat; tilted by `table.X_WT`'s rotation) or a cylinder
(`table.shape`). Its true geometry gives, at the true endpoint, the outward normal n (`surface_normal`), along which
the true contact force, its estimate and the command are compared: on a level table n is world z, so the metrics
of the main job (`hybrid_force_metrics`) are these ones there.

Every schedule starts where the link's tip is at rest (`rest_state`), comes down to `approach_height` above the
surface under it along world z, and presses along T's z (world z at the start); on a surface that is not level the
press must follow the surface: `contour.enabled` (a `ContourFollower` turns T onto the estimated normal).
"""

from __future__ import annotations

import dataclasses as dc

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

from flexdrake.control.task_schedule import TaskPhase
from flexdrake.station.scenario import Scenario

__all__ = [
    "RELEASE_TIME",
    "TASKS",
    "TASK_EXTRA_KEYS",
    "contact_metrics",
    "contact_schedule",
    "surface_normal",
]

RELEASE_TIME = 0.3
"""s: the force setpoint's ramp down to 0 before the lift (letting go gently: see `slide_phases`)."""

TASK_EXTRA_KEYS: dict[str, tuple[str, ...]] = {
    "slide": ("force_setpoint", "slide_distance", "slide_speed", "approach_height", "slide_heading_deg",
              "press_ramp"),
    "touchdown": ("force_setpoint", "approach_height", "touchdown_speed", "touchdown_height", "hold_time"),
    "ramp_step": ("force_setpoint", "approach_height", "press_ramp", "step_force", "hold_time"),
    "pivot": ("force_setpoint", "approach_height", "pivot_deg", "pivot_time", "press_ramp"),
}  # fmt: skip
"""The `extra` keys each task reads (numbers; each has a default)."""


def _surface_pose(scenario: Scenario) -> RigidTransform:
    return scenario.table.X_WT.GetDeterministicValue()


def surface_normal(scenario: Scenario, p_W: np.ndarray) -> np.ndarray:
    """Outward unit normal (world) of the scenario's surface at the point of it nearest p_W, shape (..., 3)."""
    X_WS = _surface_pose(scenario)
    R = X_WS.rotation().matrix()
    p = np.atleast_2d(np.asarray(p_W, dtype=float))
    if scenario.table.shape == "box":
        n = np.broadcast_to(R[:, 2], p.shape).copy()
    else:  # radial from the cylinder's axis (S's x, through −radius along S's z)
        p_S = (p - X_WS.translation()) @ R
        radial = p_S.copy()
        radial[:, 0] = 0.0
        radial[:, 2] += scenario.table.cylinder_radius
        n = (radial / np.linalg.norm(radial, axis=1, keepdims=True)) @ R.T
    return n if np.ndim(p_W) > 1 else n[0]


def contact_height(scenario: Scenario, x: float, y: float) -> float:
    """World z of the probe's centre when it touches the surface straight below (x, y) (m)."""
    r = scenario.link.probe_radius or 0.0
    X_WS = _surface_pose(scenario)
    R, p_S0 = X_WS.rotation().matrix(), X_WS.translation()
    if scenario.table.shape == "box":
        n = R[:, 2]
        z_surface = p_S0[2] - (n[0] * (x - p_S0[0]) + n[1] * (y - p_S0[1])) / n[2]
        return float(z_surface + r / n[2])
    # Cylinder (its axis level): the probe's centre is radius + r from the axis.
    y_S = (np.array([x, y, p_S0[2]]) - p_S0) @ R[:, 1]
    radius = scenario.table.cylinder_radius
    if abs(y_S) >= radius + r:
        raise ValueError(f"scenario {scenario.name!r}: the tip at ({x:.3f}, {y:.3f}) is not above the cylinder")
    return float(p_S0[2] - radius + np.sqrt((radius + r) ** 2 - y_S**2))


def _check_surface(scenario: Scenario) -> None:
    where = f"scenario {scenario.name!r}"
    if scenario.link.probe_radius is None:
        raise ValueError(f"{where}: link.probe_radius=None; the contact task needs the probe sphere (m)")
    if not scenario.table.enabled:
        raise ValueError(f"{where}: table.enabled=False; the contact task needs the table")
    R_WS = _surface_pose(scenario).rotation().matrix()
    if scenario.table.shape == "cylinder" and abs(R_WS[2, 2] - 1.0) > 1e-9:
        raise ValueError(
            f"{where}: table.shape='cylinder' with table.X_WT.rotation tilting its z axis; expected the cylinder's "
            "axis level (a rotation about world z only)"
        )
    if R_WS[2, 2] < 0.5:
        tilt = np.degrees(np.arccos(np.clip(R_WS[2, 2], -1.0, 1.0)))
        raise ValueError(
            f"{where}: table.X_WT.rotation tilts the surface by {tilt:.1f}°; expected at most 60° from level (the "
            "task presses from above)"
        )
    level = scenario.table.shape == "box" and np.abs(R_WS[:, 2] - [0.0, 0.0, 1.0]).max() <= 1e-12
    if not level and not scenario.contour.enabled:
        rpy_deg = np.degrees(RollPitchYaw(_surface_pose(scenario).rotation()).vector()).round(6).tolist()
        what = (
            f"table.X_WT.rotation (rpy {rpy_deg} deg) is not level"
            if scenario.table.shape == "box"
            else f"table.shape={scenario.table.shape!r} is curved"
        )
        raise ValueError(
            f"{where}: {what} and contour.enabled=False; the task presses along world z: set contour.enabled: true "
            "to follow the surface"
        )


_POSITIVE_EXTRA = ("slide_distance", "slide_speed", "touchdown_speed", "touchdown_height", "hold_time", "pivot_time",
                   "force_setpoint")  # fmt: skip
"""`extra` keys that must be > 0 (distances, speeds and times divide or set a phase's length)."""


def _check_extra(scenario: Scenario, task: str) -> None:
    """Raises ValueError naming the first `extra` key the task does not read, or whose value it cannot use."""
    where = f"scenario {scenario.name!r}"
    unknown = sorted(set(scenario.extra) - set(TASK_EXTRA_KEYS[task]))
    if unknown:
        raise ValueError(
            f"{where}: extra has unknown key(s) {unknown}; task {task!r} reads {list(TASK_EXTRA_KEYS[task])}"
        )
    for key, value in scenario.extra.items():
        if key in _POSITIVE_EXTRA and not value > 0:
            raise ValueError(f"{where}: extra.{key}={value!r}; expected a positive number")
        if key in ("press_ramp", "approach_height") and not value >= 0:
            raise ValueError(f"{where}: extra.{key}={value!r}; expected a non-negative number")


def _start(scenario: Scenario) -> tuple[list[float], list[float], float]:
    """(p0: the tip at rest, above: approach point, z_contact: the probe's centre touching below p0)."""
    from flexdrake.station.hybrid_force_run import rest_state

    _, p0 = rest_state(scenario)
    z_contact = contact_height(scenario, p0[0], p0[1])
    above = [float(p0[0]), float(p0[1]), z_contact + scenario.extra.get("approach_height", 0.004)]
    return [float(v) for v in p0], above, z_contact


def _press(force: float) -> dict:
    return {"wrench_T": [0.0] * 5 + [-force], "force_axes": [False] * 5 + [True]}


def _let_go(last: list[float]) -> list[TaskPhase]:
    """Release (the setpoint ramps to 0 with the force axis kept: lifting straight from 10 N steps the command and
    the light wrist joints answer first, rotating the link's root tip-down) and lift 5 cm in position control."""
    return [
        TaskPhase(name="release", duration=RELEASE_TIME, force_ramp=RELEASE_TIME, force_axes=[False] * 5 + [True]),
        TaskPhase(name="lift", duration=1.0, position=[last[0], last[1], last[2] + 0.05]),
    ]


def slide_phases(scenario: Scenario) -> list[TaskPhase]:
    """settle, approach, press (the force ramps over `press_ramp`), slide `slide_distance` at `slide_speed` along
    the heading `slide_heading_deg` (0: world +y; 90: world −x), hold, release, lift."""
    extra = scenario.extra
    force = extra.get("force_setpoint", 10.0)
    distance, speed = extra.get("slide_distance", 0.30), extra.get("slide_speed", 0.05)
    heading = np.radians(extra.get("slide_heading_deg", 0.0))
    ramp = extra.get("press_ramp", 1.0)
    _, above, _ = _start(scenario)
    slid = [above[0] - distance * np.sin(heading), above[1] + distance * np.cos(heading), above[2]]
    return [
        TaskPhase(name="settle", duration=0.5),
        TaskPhase(name="approach", duration=1.5, position=above),
        TaskPhase(name="press", duration=max(2.0, ramp + 0.5), force_ramp=ramp, **_press(force)),
        TaskPhase(name="slide", duration=distance / speed, position=slid, profile="linear", **_press(force)),
        TaskPhase(name="hold", duration=0.5, **_press(force)),
        *_let_go(slid),
    ]


def touchdown_phases(scenario: Scenario) -> list[TaskPhase]:
    """settle, approach to `touchdown_height` above the surface, touchdown: straight down at `touchdown_speed`
    (position control) to where the probe should touch, then press: force control at the setpoint at once (a
    position-targeted approach: a tip that is lower than the controller believes hits early, at speed, and is
    pushed on into the surface), hold, release, lift."""
    extra = scenario.extra
    force, speed = extra.get("force_setpoint", 10.0), extra.get("touchdown_speed", 0.05)
    height = extra.get("touchdown_height", 0.02)
    p0, _, z_contact = _start(scenario)
    high = [p0[0], p0[1], z_contact + height]
    touch = [p0[0], p0[1], z_contact]
    return [
        TaskPhase(name="settle", duration=0.5),
        TaskPhase(name="approach", duration=1.5, position=high),
        TaskPhase(name="touchdown", duration=height / speed, position=touch, profile="linear"),
        TaskPhase(name="press", duration=extra.get("hold_time", 2.0), **_press(force)),
        *_let_go(touch),
    ]


def ramp_step_phases(scenario: Scenario) -> list[TaskPhase]:
    """settle, approach, press: the force ramps to the setpoint in `press_ramp` (fast: the probe is driven onto the
    surface by force control), hold, step: the setpoint steps to `step_force`, step_back: and back, release, lift."""
    extra = scenario.extra
    force, step = extra.get("force_setpoint", 10.0), extra.get("step_force", 15.0)
    hold = extra.get("hold_time", 1.5)
    _, above, _ = _start(scenario)
    return [
        TaskPhase(name="settle", duration=0.5),
        TaskPhase(name="approach", duration=1.5, position=above),
        TaskPhase(name="press", duration=hold, force_ramp=extra.get("press_ramp", 0.1), **_press(force)),
        TaskPhase(name="step", duration=hold, **_press(step)),
        TaskPhase(name="step_back", duration=hold, **_press(force)),
        *_let_go(above),
    ]


def pivot_phases(scenario: Scenario) -> list[TaskPhase]:
    """settle, approach, press, pivot: T turns by `pivot_deg` about world z (the press axis) in `pivot_time` with
    its origin kept: the arm swings round the contact point, the tip pressing, hold, release, lift."""
    extra = scenario.extra
    force, yaw = extra.get("force_setpoint", 10.0), np.radians(extra.get("pivot_deg", 20.0))
    ramp = extra.get("press_ramp", 1.0)
    _, above, _ = _start(scenario)
    rpy = list(scenario.schedule.rpy_WT)
    return [
        TaskPhase(name="settle", duration=0.5),
        TaskPhase(name="approach", duration=1.5, position=above),
        TaskPhase(name="press", duration=max(2.0, ramp + 0.5), force_ramp=ramp, **_press(force)),
        TaskPhase(name="pivot", duration=extra.get("pivot_time", 4.0), rpy_WT=[rpy[0], rpy[1], rpy[2] + yaw],
                  **_press(force)),
        TaskPhase(name="hold", duration=0.5, **_press(force)),
        *_let_go(above),
    ]  # fmt: skip


TASKS = {"slide": slide_phases, "touchdown": touchdown_phases, "ramp_step": ramp_step_phases, "pivot": pivot_phases}
"""Contact tasks by name: each fills a scenario's empty schedule."""


def contact_schedule(scenario: Scenario, task: str = "slide") -> Scenario:
    """`scenario` with its schedule filled by `task` (a copy; a scenario that has phases is returned as is).

    Raises:
        ValueError: for an unknown task, extra keys the task does not read, or a surface it cannot work on.
    """
    if task not in TASKS:
        raise ValueError(f"scenario {scenario.name!r}: task={task!r}; expected one of {sorted(TASKS)}")
    _check_surface(scenario)
    _check_extra(scenario, task)
    if scenario.schedule.phases:
        return scenario
    p0, _, _ = _start(scenario)
    schedule = dc.replace(scenario.schedule, start_position=p0, phases=TASKS[task](scenario))
    scheduled = dc.replace(scenario, schedule=schedule)
    scheduled.validate()  # the periods against the duration, now that the schedule gives it
    return scheduled


def _rms(x: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(x**2))) if x.size else None


def _max(x: np.ndarray) -> float | None:
    return float(np.max(x)) if x.size else None


def contact_arrays(scenario: Scenario, log: dict) -> dict[str, np.ndarray]:
    """Per log sample: the true surface normal at the true tip `n`, the true normal force `normal`, its estimate
    `estimate` (the estimated force along the true normal), the command `commanded` (N), `contact` (bool)."""
    n = surface_normal(scenario, log["X_WCn_true"][:, :3])
    return {
        "n": n,
        "normal": np.sum(log["contact_force_W"] * n, axis=1),
        "estimate": np.sum(log["F_Cno_W_est"][:, 3:6] * n, axis=1),
        "commanded": -log["F_desired_T"][:, 5],
        "contact": log["in_contact"][:, 0] > 0.5,
    }


METRICS = (
    "first_contact_time_s", "precontact_phantom_max_N", "pressing_samples", "force_rms_error_N", "force_max_error_N",
    "estimate_vs_true_rms_N", "estimate_vs_true_max_N", "estimate_vs_true_vector_rms_N",
    "estimate_vs_true_max_while_valid_N", "after_contact_estimate_rms_N", "after_contact_estimate_max_N",
    "after_impact_estimate_rms_N", "impact_peak_N", "impact_overshoot_N", "contact_losses", "bounces",
    "impact_rebounds", "settling_time_s", "tangential_rms_error_mm", "tangential_max_error_mm",
    "effort_saturation_fraction", "estimate_valid_fraction",
)  # fmt: skip
"""The names `contact_metrics` returns (a suite's thresholds and limits must name these, or a run's
`real_time_factor`, `wall_time_s`)."""

IMPACT_WINDOW = 0.5
"""s: the window after first contact (and after a step of the command) in which the impact is scored (`impact_*`,
`after_contact_*`) and which the steady metrics leave out."""


REBOUND_TIME = 0.008
"""s: separations from the surface shorter than this (two control periods; at most one 4 ms log sample) are the
probe's own rebound at impact, not a controller's bounce: the probe's point contact (2e5 N/m with Hunt–Crossley
dissipation 5 s/m) has a coefficient of restitution near 0.8 at 5 cm/s, so it leaves the surface for a few ms
whatever the arm does, and a 500 Hz controller sees that for at most two periods. They are counted apart
(`impact_rebounds`)."""

IMPACT_SKIP = 0.02
"""s: the impact's first instants, left out of `after_impact_estimate_rms_N`: the gauges see a contact-force change
only as the link responds (a quarter period of its first mode, ~20 ms), so no causal estimate can follow it there
(docs/math.md section 3.9: an exact estimate two gauge samples late already scores 0.54 N RMS over the window on
1 ms samples, 0.9 N on the suite's 4 ms log samples)."""


def contact_metrics(scenario: Scenario, log: dict, *, effort_limits: np.ndarray | None = None) -> dict:
    """The test bench's metrics of one contact run (N, mm, s; None where a run has no such window).

    Windows: *pressing* is from first contact to the start of "release" (or the run's end); *steady* is pressing
    without the `IMPACT_WINDOW` after first contact and after every step of the command (> 0.5 N in one sample);
    *before contact* is from 0.3 s (the estimate's start-up) to 20 ms before first contact.

    - `force_rms_error_N`, `force_max_error_N`: true normal force − command, steady;
    - `estimate_vs_true_rms_N`, `estimate_vs_true_max_N`: estimated − true normal force, steady;
    - `estimate_vs_true_vector_rms_N`: |estimated − true force vector|, steady (includes the poorly observed axial
      component and the friction);
    - `estimate_vs_true_max_while_valid_N`: the largest |estimated − true normal force| over the steady samples the
      estimate calls valid (a fault must end in a re-fit or `valid` = 0, never in a wrong number);
    - `precontact_phantom_max_N`: the largest |estimated force| before contact (nothing touches the tip);
    - `after_contact_estimate_rms_N`, `after_contact_estimate_max_N`: estimated − true normal force in the
      `IMPACT_WINDOW` after first contact; `after_impact_estimate_rms_N` the same from `IMPACT_SKIP` after it on
      (the impact's first milliseconds, which no estimator fed by the gauges can follow, left out);
    - `impact_peak_N`: the largest true normal force in that window; `impact_overshoot_N`: its excess over the
      command's largest value there;
    - `contact_losses`: times the contact is lost while pressing, for `REBOUND_TIME` or longer; `bounces` the same
      in the impact window; `impact_rebounds` the shorter separations there (the probe's own rebound);
    - `settling_time_s`: from first contact until the true normal force last leaves ±5 % of the command (before
      "release" or the command's next step);
    - `tangential_rms_error_mm`, `tangential_max_error_mm`: horizontal distance of the true tip from the desired
      path while pressing (the path is drawn level, the surface may not be);
    - `effort_saturation_fraction`: fraction of samples with a joint torque at its effort limit;
    - `estimate_valid_fraction`, `first_contact_time_s`, `pressing_samples`.
    """
    t = log["t"]
    a = contact_arrays(scenario, log)
    names = [p.name for p in scenario.schedule.phases]
    t_end = scenario.schedule.phase_start(names.index("release")) if "release" in names else float(t[-1]) + 1.0
    started = t >= min(0.3, float(t[-1]))
    touching = a["contact"] & (t < t_end) & started
    first = int(np.argmax(touching)) if np.any(touching) else None
    out: dict = {"first_contact_time_s": None if first is None else float(t[first])}
    err, est_err = a["normal"] - a["commanded"], a["estimate"] - a["normal"]
    before = started & (t < (t[first] - 0.02 if first is not None else t_end))
    out["precontact_phantom_max_N"] = _max(np.linalg.norm(log["F_Cno_W_est"][before, 3:6], axis=1))
    steps = np.nonzero(np.abs(np.diff(a["commanded"])) > 0.5)[0] + 1
    if first is None:
        pressing = steady = impact = np.zeros_like(t, dtype=bool)
    else:
        pressing = (t >= t[first]) & (t < t_end)
        impact = pressing & (t < t[first] + IMPACT_WINDOW)
        quiet = ~impact
        for k in steps:
            quiet &= ~((t >= t[k]) & (t < t[k] + IMPACT_WINDOW))
        steady = pressing & quiet
    out["pressing_samples"] = int(np.sum(pressing))
    out["force_rms_error_N"] = _rms(err[steady])
    out["force_max_error_N"] = _max(np.abs(err[steady]))
    out["estimate_vs_true_rms_N"] = _rms(est_err[steady])
    out["estimate_vs_true_max_N"] = _max(np.abs(est_err[steady]))
    vector = np.linalg.norm(log["F_Cno_W_est"][:, 3:6] - log["contact_force_W"], axis=1)
    out["estimate_vs_true_vector_rms_N"] = _rms(vector[steady])
    valid = log["valid"][:, 0] > 0.5
    out["estimate_vs_true_max_while_valid_N"] = _max(np.abs(est_err[steady & valid]))
    out["after_contact_estimate_rms_N"] = _rms(est_err[impact])
    out["after_contact_estimate_max_N"] = _max(np.abs(est_err[impact]))
    settled = impact & (t >= (t[first] if first is not None else 0.0) + IMPACT_SKIP)
    out["after_impact_estimate_rms_N"] = _rms(est_err[settled])
    out["impact_peak_N"] = _max(a["normal"][impact])
    out["impact_overshoot_N"] = (
        None if not np.any(impact) else float(np.max(a["normal"][impact]) - np.max(a["commanded"][impact]))
    )

    def separations(window: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(start times, durations) (s) of the runs without contact inside `window`, each measured to the contact's
        return (or to the window's end)."""
        c, tw = a["contact"][window], t[window]
        starts = np.nonzero(c[:-1] & ~c[1:])[0] + 1
        durations = []
        for k in starts:
            back = np.nonzero(c[k:])[0]
            durations.append((tw[k + back[0]] if back.size else tw[-1] + (tw[-1] - tw[-2])) - tw[k])
        return tw[starts], np.asarray(durations)

    gap_starts, gaps = separations(pressing) if first is not None else (np.zeros(0), np.zeros(0))
    # The impact window's separations: those that start in it, each measured to its end (not cut at the window's).
    impact_gaps = gaps[gap_starts < t[first] + IMPACT_WINDOW] if first is not None else gaps
    rebound = REBOUND_TIME - 1e-6  # the durations are sums of log periods: not exact in binary
    out["contact_losses"] = int(np.sum(gaps >= rebound))
    out["bounces"] = int(np.sum(impact_gaps >= rebound))
    out["impact_rebounds"] = int(np.sum(impact_gaps < rebound))
    settling = None
    if first is not None:  # within the first contact's command, before any later step of it
        later = [k for k in steps if t[k] > t[first] + IMPACT_WINDOW]
        until = t[later[0]] if later else t_end
        window = pressing & (t < until) & (np.abs(a["commanded"]) > 1e-9)
        outside = window & (np.abs(err) > 0.05 * np.abs(a["commanded"]))
        inside = np.nonzero(window)[0]
        if inside.size and not outside[inside[-1]]:  # settled by the window's end (else: None, which fails)
            last = np.nonzero(outside)[0]
            settling = float(t[last[-1]] - t[first]) if last.size else 0.0
    out["settling_time_s"] = settling
    tangential = 1e3 * np.linalg.norm(log["X_WCn_true"][:, :2] - log["X_WT_desired"][:, :2], axis=1)
    out["tangential_rms_error_mm"] = _rms(tangential[pressing])
    out["tangential_max_error_mm"] = _max(tangential[pressing])
    if effort_limits is not None and "actuation" in log:
        at_limit = np.any(np.abs(log["actuation"]) >= 0.999 * np.asarray(effort_limits), axis=1)
        out["effort_saturation_fraction"] = float(np.mean(at_limit))
    out["estimate_valid_fraction"] = float(np.mean(log["valid"][:, 0] > 0.5))
    return out
