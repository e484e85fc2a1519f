"""The endpoint wrench on a moving arm (issue 12): phantom force with the clamp's motion from none, the joints or the
IMU, against the targets; and the compensation's cost.

Motion cases: the arm_motion family of `sims/scenarios.yaml` (nothing touches the tip, so the true endpoint wrench is
zero and every estimated newton is phantom): at rest, the shipped waypoints, the faster waypoints (~21 rad/s² peak joint
acceleration), a 90° base swing in 1.0 s and in 0.6 s. Each runs with `estimator.inertia` none, joints, imu (the
station's IMU, `ImuNoiseConfig.mems()`: 150 µg/√Hz, 0.005 °/s/√Hz, mg biases, its accelerometer sampling "mean") and, as
diagnostics, imu with an ideal IMU and imu with an instant accelerometer (Drake's `Accelerometer`, the plant's v̇ port;
the same samples as "mean" at the scenarios' 1 kHz, one plant step per sample: `--sample-period 0.002` runs the cases at
the station's 500 Hz, where they differ); 1 µε gauges. Reported per case and source: flexdrake's RMS and max |force| of
F_Cno_W (and RMS |moment|) while the arm moves (over the whole run at rest), the wrist F/T baseline's, and flexdrake's
RMS endpoint position error while moving.

Targets (issue 12's closing note): at ~20 rad/s² phantom force ≤ 0.25 N RMS and ≤ 1/4 of the baseline's; 90°
base swing in 1 s ≤ 0.3 N RMS, in 0.6 s ≤ 1.5 N RMS; at rest no worse than today (0.14 N RMS / 0.40 N max, read
to their printed precision: < 0.145 / < 0.405 N); pose ≤ 0.1 mm RMS while moving; the compensation adds ≤ 5 % of
the plant step to the sensing chain.

Cost: the plant (UR5e + the default link, Gauss N = 5, 1 ms "lagged" steps) under Drake's C++
InverseDynamicsController through a joint move, then the same with the station's fused sensing at the main job's
settings (500 Hz, selfweight model, prior, 1 µε) with inertia none, imu, joints and (information) imu with an
instant accelerometer. Interleaved, `--repeats` times each, timed in 0.1 s slices, best per slice (as
`bench_sensing.py`). The compensation's added cost is (T_inertia − T_none) / T_plant, by the simulating thread's CPU
time (the verdict: another process on the shared cores cannot inflate it) and by wall time (reported beside it), in
`--processes` fresh processes one after the other: the median over them counts (each process's are in the JSON).

    ./run python -m benchmarks.bench_dynamic_wrench [--cases rest,shipped,...] [--repeats 3] [--processes 3]
        [--no-cost] [--sample-period 0.002]

Writes benchmarks/results/dynamic_wrench.json (`dynamic_wrench_T2ms.json` with `--sample-period 0.002`).
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import multiprocessing
import tempfile
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from benchmarks._common import moving_ur5e_with_link, print_table, slice_times, write_json
from flexdrake.core.estimator_config import EstimatorConfig
from flexdrake.core.params import FlexibleLinkParams
from flexdrake.sim.imu import ImuNoiseConfig
from flexdrake.sim.models import UR5E_HOME_Q
from flexdrake.sim.strain_gauges import GaugeNoiseConfig
from flexdrake.station import arm_motion_run as job
from flexdrake.station.scenario import Scenario, load_scenario
from flexdrake.station.simulated_sensing import AddSimulatedFlexibleLinkSensing

SCENARIOS = Path(__file__).resolve().parents[1] / "sims" / "scenarios.yaml"
CASES = {  # key: (label, scenario name in sims/scenarios.yaml)
    "rest": ("at rest", "arm_motion_rest"),
    "shipped": ("shipped arm_motion", "arm_motion"),
    "fast": ("faster waypoints", "arm_motion_fast"),
    "swing_1s": ("90° base swing in 1.0 s", "arm_motion_swing_1s"),
    "swing_0p6s": ("90° base swing in 0.6 s", "arm_motion_swing_0p6s"),
}
SOURCES = ("none", "joints", "imu", "imu_ideal", "imu_instant")
IDEAL_IMU = ImuNoiseConfig()
COMPENSATED = ("imu", "joints", "imu_instant")
"""The cost's variants with a clamp motion, each against "none"."""
INSTANT = "instant"  # the imu_instant source's `accelerometer_sampling` (Drake's Accelerometer at the instant)
REST_RMS, REST_MAX = 0.145, 0.405  # N: "no worse than 0.14 / 0.40 N", the numbers to their precision
TARGETS = {"fast": 0.25, "swing_1s": 0.3, "swing_0p6s": 1.5}  # N RMS while moving
FAST_BASELINE_FRACTION = 0.25
POSE_RMS_MM = 0.1
COST_FRACTION = 0.05
SLICE = 0.1  # s


def scenario_for(case: str, source: str, folder: str, sample_period: float | None = None) -> Scenario:
    """The case's scenario with `source`'s clamp motion (and the gauges' and estimator's `sample_period`, s, if
    given)."""
    default = load_scenario(data=job.DEFAULT_SCENARIO)
    scenario = load_scenario(filename=SCENARIOS, scenario_name=CASES[case][1], defaults=default)
    inertia = "imu" if source.startswith("imu") else source
    scenario.estimator = dc.replace(scenario.estimator, inertia=inertia)
    if sample_period is not None:
        scenario.estimator = dc.replace(scenario.estimator, sample_period=sample_period)
    if source == "imu_ideal":
        scenario.imu = IDEAL_IMU
    elif source == "imu_instant":
        scenario.imu = dc.replace(scenario.imu, accelerometer_sampling=INSTANT)
    scenario.name = f"{case}_{source}"
    scenario.output_folder = folder
    return scenario


def peak_joint_acceleration(scenario: Scenario) -> float:
    """max over joints and time of |q̈| of the commanded trajectory (rad/s²)."""
    trajectory, (t0, t1) = job.joint_trajectory(scenario)
    acceleration = trajectory.derivative(2)
    t = np.linspace(t0, t1, 4001)
    return float(max(np.max(np.abs(acceleration.value(ti))) for ti in t))


def motion_cases(cases: list[str], folder: str, sample_period: float | None = None) -> list[dict]:
    rows = []
    for case in cases:
        for source in SOURCES:
            scenario = scenario_for(case, source, folder, sample_period)
            start = time.perf_counter()
            summary = job.run(scenario, quiet=True, record=False)
            window = "all" if case == "rest" else "moving"
            f, b = summary["flexdrake"][window], summary["baseline"][window]
            rows.append(
                {
                    "case": case,
                    "label": CASES[case][0],
                    "source": source,
                    "window": window,
                    "peak_joint_acceleration_rad_s2": peak_joint_acceleration(scenario),
                    "flexdrake_phantom_force_rms_N": f["phantom_force_rms_N"],
                    "flexdrake_phantom_force_max_N": f["phantom_force_max_N"],
                    "flexdrake_phantom_moment_rms_Nm": f["phantom_moment_rms_Nm"],
                    "baseline_phantom_force_rms_N": b["phantom_force_rms_N"],
                    "baseline_phantom_force_max_N": b["phantom_force_max_N"],
                    "flexdrake_position_rms_mm": f["position_rms_mm"],
                    "real_time_factor": summary["real_time_factor"],
                    "wall_s": time.perf_counter() - start,
                }
            )
            print(
                f"{case:>11s} {source:>9s}: phantom {f['phantom_force_rms_N']:.3f} / {f['phantom_force_max_N']:.3f} N"
                f" (baseline {b['phantom_force_rms_N']:.3f} / {b['phantom_force_max_N']:.3f}), pose "
                f"{f['position_rms_mm']:.3f} mm, rtf {summary['real_time_factor']:.2f}",
                flush=True,
            )
    return rows


def verdicts(rows: list[dict]) -> dict[str, dict[str, bool | None]]:
    """Per source: each target passed (True), failed (False) or not measured (None)."""
    by = {(r["case"], r["source"]): r for r in rows}
    out: dict[str, dict[str, bool | None]] = {}
    for source in SOURCES:
        v: dict[str, bool | None] = {}
        r = by.get(("rest", source))
        v["rest_no_worse"] = (
            None
            if r is None
            else bool(r["flexdrake_phantom_force_rms_N"] < REST_RMS and r["flexdrake_phantom_force_max_N"] < REST_MAX)
        )
        r = by.get(("fast", source))
        v["fast_rms_le_0.25N"] = None if r is None else bool(r["flexdrake_phantom_force_rms_N"] <= TARGETS["fast"])
        v["fast_le_quarter_baseline"] = (
            None
            if r is None
            else bool(r["flexdrake_phantom_force_rms_N"] <= FAST_BASELINE_FRACTION * r["baseline_phantom_force_rms_N"])
        )
        for case, key in (("swing_1s", "swing_1s_rms_le_0.3N"), ("swing_0p6s", "swing_0p6s_rms_le_1.5N")):
            r = by.get((case, source))
            v[key] = None if r is None else bool(r["flexdrake_phantom_force_rms_N"] <= TARGETS[case])
        moving = [r for r in rows if r["source"] == source and r["case"] != "rest"]
        v["pose_rms_le_0.1mm_moving"] = (
            None if not moving else bool(all(r["flexdrake_position_rms_mm"] <= POSE_RMS_MM for r in moving))
        )
        out[source] = v
    return out


# ---------------------------------------------------------------------------------------------------- cost
def _build_cost(inertia: str | None, link: FlexibleLinkParams, duration: float, imu: ImuNoiseConfig | None = None):
    """The plant under a C++ controller; with `inertia` not None, + the station's fused sensing with that source
    (the IMU `imu`, default the station's MEMS part)."""
    builder = DiagramBuilder()
    plant, arm, model, control_plant, flange = moving_ur5e_with_link(builder, link, duration)
    if inertia is not None:
        AddSimulatedFlexibleLinkSensing(
            builder=builder,
            plant=plant,
            control_plant=control_plant,
            link_model=model,
            flange_frame=flange,
            gauges=GaugeNoiseConfig(white_noise_stddev=1e-6),
            estimator=EstimatorConfig(sample_period=2e-3, inertia=inertia),
            imu=ImuNoiseConfig.mems() if imu is None else imu,
            add_baselines=False,
            fused=True,
        )
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), arm, UR5E_HOME_Q)
    return diagram, context, control_plant


def _slices(built, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """(wall times, this thread's CPU times) of the run's 0.1 s slices (s)."""
    diagram, context, _ = built
    simulator = Simulator(diagram, context.Clone())
    simulator.Initialize()
    times = slice_times(simulator, duration, SLICE)
    return np.array(times["wall"]), np.array(times["cpu"])


def cost_in_processes(processes: int, repeats: int, duration: float) -> dict:
    """`cost` measured in `processes` fresh processes one after the other (each interleaved in itself): every
    number the median over them, the verdicts of the medians, and each process's own under "processes". (One
    process's ratios move by ±1.5 points of the plant step with how its code and data land in the caches: measured,
    docs/simulation.md section 6.)"""
    context = multiprocessing.get_context("spawn")
    runs = []
    for _ in range(processes):
        with context.Pool(1) as pool:
            runs.append(pool.apply(cost, (repeats, duration)))
    out: dict = {k: float(np.median([r[k] for r in runs])) for k, v in runs[0].items() if not isinstance(v, bool)}
    for suffix in ("", "_wall"):
        for k in COMPENSATED:
            out[f"{k}_added_le_5pct{suffix}"] = bool(out[f"{k}_added_fraction_of_plant_step{suffix}"] <= COST_FRACTION)
    out["processes"] = runs
    return out


def cost(repeats: int, duration: float) -> dict:
    """The compensation's cost, by two clocks over the same interleaved runs: wall time, and the simulating thread's
    CPU time (`time.thread_time`), which another tenant of the shared cores cannot inflate (the simulation is
    single-threaded). Best per slice over the repeats, summed; the verdict is the CPU time's, the wall time's is
    reported beside it (`*_wall`)."""
    link = FlexibleLinkParams.paper_link()
    variants = {"plant": None, "none": "none", "imu": "imu", "joints": "joints", "imu_instant": "imu"}
    instant = dc.replace(ImuNoiseConfig.mems(), accelerometer_sampling=INSTANT)  # the plant's v̇ port (information)
    built = {k: _build_cost(v, link, duration, instant if k == "imu_instant" else None) for k, v in variants.items()}
    best = {clock: {k: None for k in variants} for clock in ("wall", "cpu")}
    for _ in range(repeats):  # interleaved
        for k in variants:
            for clock, t in zip(("wall", "cpu"), _slices(built[k], duration), strict=True):
                best[clock][k] = t if best[clock][k] is None else np.minimum(best[clock][k], t)
    steps = round(duration / Scenario().plant_config.time_step)
    out = {}
    for clock, suffix in (("cpu", ""), ("wall", "_wall")):
        per_step = {k: float(v.sum()) / steps for k, v in best[clock].items()}
        out.update({f"{k}_us_per_step{suffix}": 1e6 * v for k, v in per_step.items()})
        for k in COMPENSATED:
            added = (per_step[k] - per_step["none"]) / per_step["plant"]
            out[f"{k}_added_fraction_of_plant_step{suffix}"] = added
            out[f"{k}_added_le_5pct{suffix}"] = bool(added <= COST_FRACTION)
        out[f"sensing_none_fraction_of_plant_step{suffix}"] = (per_step["none"] - per_step["plant"]) / per_step["plant"]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", default=",".join(CASES), help=f"comma-separated subset of {list(CASES)}")
    parser.add_argument("--repeats", type=int, default=3, help="interleaved runs per cost variant; the best counts")
    parser.add_argument("--cost-duration", type=float, default=1.0, help="simulated seconds per cost run")
    parser.add_argument(
        "--processes", type=int, default=3, help="fresh processes measuring the cost, one after the other; the median"
    )
    parser.add_argument("--no-cost", action="store_true", help="skip the cost measurement")
    parser.add_argument(
        "--sample-period",
        type=float,
        default=None,
        help="the gauges' and estimator's period for the motion cases (s; default the scenarios' 0.001); the JSON "
        "of another period is written under its own name",
    )
    args = parser.parse_args()
    cases = [c for c in args.cases.split(",") if c]
    unknown = sorted(set(cases) - set(CASES))
    if unknown:
        raise SystemExit(f"--cases: unknown {unknown}; expected some of {list(CASES)}")
    with tempfile.TemporaryDirectory() as folder:
        rows = motion_cases(cases, folder, args.sample_period)
    print_table(
        "phantom endpoint force |f| of F_Cno_W while moving (at rest: the whole run); 1 µε gauges",
        ["case", "peak q̈ (rad/s²)", "source", "RMS (N)", "max (N)", "baseline RMS / max (N)", "pose RMS (mm)"],
        [
            [
                r["label"],
                f"{r['peak_joint_acceleration_rad_s2']:.1f}",
                r["source"],
                f"{r['flexdrake_phantom_force_rms_N']:.3f}",
                f"{r['flexdrake_phantom_force_max_N']:.3f}",
                f"{r['baseline_phantom_force_rms_N']:.3f} / {r['baseline_phantom_force_max_N']:.3f}",
                f"{r['flexdrake_position_rms_mm']:.3f}",
            ]
            for r in rows
        ],
    )
    verdict = verdicts(rows)
    result: dict = {"cases": rows, "targets": verdict, "sample_period": args.sample_period}
    if not args.no_cost:
        result["cost"] = cost_in_processes(args.processes, args.repeats, args.cost_duration)
        for k in ("imu", "joints"):
            verdict[k]["cost_added_le_5pct_of_plant_step"] = result["cost"][f"{k}_added_le_5pct"]
    keys = sorted({k for v in verdict.values() for k in v})
    print_table(
        "targets (pass / FAIL / - not measured)",
        ["target", *SOURCES],
        [[k, *("-" if verdict[s].get(k) is None else ("pass" if verdict[s][k] else "FAIL") for s in SOURCES)]
         for k in keys],
    )  # fmt: skip
    if "cost" in result:
        c = result["cost"]
        for suffix, clock in (("", "CPU time"), ("_wall", "wall time")):
            print(
                f"\ncost per 1 ms plant step ({clock}): plant {c['plant_us_per_step' + suffix]:.0f} µs; sensing "
                f"(none) +{100 * c['sensing_none_fraction_of_plant_step' + suffix]:.1f} %; compensation imu +"
                f"{100 * c['imu_added_fraction_of_plant_step' + suffix]:.1f} %, joints +"
                f"{100 * c['joints_added_fraction_of_plant_step' + suffix]:.1f} % of the plant step (imu with an "
                "instant accelerometer, the plant's v̇ port: "
                f"+{100 * c['imu_instant_added_fraction_of_plant_step' + suffix]:.1f} %)"
            )
        for k in COMPENSATED:
            each = " / ".join(f"{100 * r[f'{k}_added_fraction_of_plant_step']:+.1f}" for r in c["processes"])
            print(f"{k}: {each} % in the {len(c['processes'])} processes (CPU time; the median counts)")
    name = "dynamic_wrench" if args.sample_period is None else f"dynamic_wrench_T{1e3 * args.sample_period:g}ms"
    write_json(name, result)


if __name__ == "__main__":
    main()
