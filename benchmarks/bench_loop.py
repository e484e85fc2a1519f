"""The main job's flexdrake run against its bare plant (issue 11): how much the sensing and control loop costs.

Cases, interleaved in one process (the machine is shared: ratios, not absolute times):

- "bare plant": the main job's plant (the scenario's arm, link file, joint placement and segment count, plant
  config; no table, so no contact) held at the initial joint positions by Drake's C++ `PidController` (torque gains
  a triple pole at 12 rad/s scaled by each joint's inertia), no sensing;
- "flexdrake run": `station.hybrid_force_run.build_controlled_diagram(scenario, "flexdrake")` from rest, the main
  job's schedule (approach, contact, slide);
- "baseline run": the same with the rigid-link + wrist-sensor baseline (for information);
- "flexdrake run, inertia none" (information): the flexdrake run without the IMU chain and the body-force model's
  motion terms (the main job's estimator compensates the link's inertia with the IMU by default);
- "flexdrake run, instant accelerometer" (information): the flexdrake run with the IMU's accelerometer sampled at
  instants (`imu.accelerometer_sampling: instant`: the plant's v̇ port read at every gauge sample) instead of the
  default mean over each sample period (the difference of the samples' v);
- "the main job's plant work, C++ only" (information): the main job's scene (table, probe, contact) driven through
  the flexdrake run's own motion by C++ systems alone: its logged joint torques as feed-forward plus the same
  `PidController` tracking its logged joint states (`TrajectorySource`s, first-order holds of the 4 ms log), no
  sensing. The probe touches, presses and slides as in the run (reported: its contact time and mean normal force
  against the run's), so this is what the plant's own contact dynamics cost: the floor of any loop running the main
  job, Python or not. `speed_vs_replay` is each case's speed against it.

Each is timed over the same simulated span (`--duration`, from t = 0; default the whole schedule) in slices of
`--slice` simulated seconds; a case's time is the sum over slices of that slice's best over the `--repeats` (as
`bench_sensing` and `bench_dynamic_wrench` time theirs): the same part of the same motion in every case, each slice
from its least disturbed run, since another tenant of the shared machine only ever adds time. The best whole run, what
this benchmark reported before, is printed beside it (in a busy hour one run's five repeats of the main job took 1.72
to 2.19 s of CPU time: docs/simulation.md section 3). The cases run in a new (seeded) order in each repeat: in a fixed
order a case's speed depends on the one run before it (measured on the main job's run: docs/simulation.md section 6).
Two clocks over the same runs: the simulating thread's CPU time (`time.thread_time`, `--clock cpu`, the default: the
time the thread waits for a core another tenant of the shared machine holds is not counted; the simulation is
single-threaded) and the wall time (`--clock wall`); the JSON keeps both. Target: the flexdrake run ≥ 30 % of the bare
plant's speed (simulated s per s of the chosen clock).

    ./run python -m benchmarks.bench_loop [--repeats 3] [--duration S] [--clock cpu|wall] [--slice 0.5]
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import importlib.metadata
import os
import random

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.controllers import PidController
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from benchmarks._common import print_table, slice_times, write_json
from flexdrake.sim.models import AddTable
from flexdrake.sim.simulated_link import AddFlexibleLink
from flexdrake.station import hybrid_force_run
from flexdrake.station.flexible_arm_station import _add_arm
from flexdrake.station.scenario import load_scenario

TARGET = 0.30
SLICE = 0.5  # simulated s per timed slice
BANDWIDTH = 12.0  # rad/s


def bare_plant(scenario, q_rest: np.ndarray, *, scene: bool = False, replay: dict | None = None):
    """The scenario's arm and link, held at rest by a C++ PidController, no sensing; no table (the issue's bare
    plant), or with `scene` the main job's table and the probe's contact geometry (held above the table: no
    contact), the floor of any loop over the main job's scene. With `replay` (a flexdrake run's log) the scene is
    driven through that run's motion: its torques fed forward, its joint states tracked by the PID. Returns
    (simulator, plant)."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(scenario.plant_config, builder)
    arm = _add_arm(plant, scenario)
    link = scenario.link.load_params()
    AddFlexibleLink(
        plant,
        link,
        flange_frame=plant.GetFrameByName(scenario.arm.flange_frame, arm),
        X_FC0=scenario.link.X_FC0.GetDeterministicValue(),
        num_segments=scenario.link.num_segments,
        joint_placement=scenario.link.joint_placement,
        node_joint=scenario.link.node_joint,
        damping_ratio=scenario.link.damping_ratio or 0.03,
        probe_radius=scenario.link.probe_radius if scene else None,
    )
    if scene:
        X_WS = scenario.table.X_WT.GetDeterministicValue()
        AddTable(plant, X_WT=X_WS @ RigidTransform([0.0, 0.0, -0.025]))
    plant.Finalize()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q_rest)
    arm_v = [
        plant.get_joint(j).velocity_start() for j in plant.GetJointIndices(arm) if plant.get_joint(j).num_velocities()
    ]
    inertia = np.diag(plant.CalcMassMatrix(context))[arm_v]
    w = BANDWIDTH
    pid = builder.AddSystem(PidController(3 * w**2 * inertia, w**3 * inertia, 3 * w * inertia))
    q_arm = plant.GetPositions(context, arm)
    builder.Connect(plant.get_state_output_port(arm), pid.get_input_port_estimated_state())
    if replay is None:
        home = builder.AddSystem(ConstantVectorSource(np.concatenate([q_arm, np.zeros(len(arm_v))])))
        builder.Connect(home.get_output_port(), pid.get_input_port_desired_state())
        builder.Connect(pid.get_output_port_control(), plant.get_actuation_input_port(arm))
    else:
        t = replay["t"]
        states = builder.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(t, replay["arm_state"].T)))
        torques = builder.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(t, replay["actuation"].T)))
        total = builder.AddSystem(Adder(2, len(arm_v)))
        builder.Connect(states.get_output_port(), pid.get_input_port_desired_state())
        builder.Connect(pid.get_output_port_control(), total.get_input_port(0))
        builder.Connect(torques.get_output_port(), total.get_input_port(1))
        builder.Connect(total.get_output_port(), plant.get_actuation_input_port(arm))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    plant.SetPositions(plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()), q_rest)
    return simulator, plant


def replay_contact(scenario, q_rest: np.ndarray, log: dict) -> dict:
    """The replay's contact against the run's: time in contact (s) and mean normal force while in contact (N)."""
    simulator, plant = bare_plant(scenario, q_rest, scene=True, replay=log)
    simulator.Initialize()
    context = simulator.get_context()
    period = float(np.median(np.diff(log["t"])))
    in_contact, forces = 0, []
    while context.get_time() < log["t"][-1] - 1e-9:
        simulator.AdvanceTo(context.get_time() + period)
        results = plant.get_contact_results_output_port().Eval(plant.GetMyContextFromRoot(context))
        f = sum(results.point_pair_contact_info(i).contact_force()[2] for i in range(results.num_point_pair_contacts()))
        f += sum(results.hydroelastic_contact_info(i).F_Ac_W().translational()[2]
                 for i in range(results.num_hydroelastic_contacts()))  # fmt: skip
        if abs(f) > 0.0:
            in_contact += 1
            forces.append(abs(f))
    run_contact = np.ravel(log["in_contact"]) > 0.5
    return {
        "replay_contact_s": in_contact * period,
        "run_contact_s": float(run_contact.sum() * period),
        "replay_mean_normal_force_N": float(np.mean(forces)) if forces else None,
        "run_mean_normal_force_N": float(np.mean(np.abs(log["contact_force_W"][run_contact, 2]))),
    }


def controlled(scenario, sensing: str, q_rest: np.ndarray):
    diagram, _loggers, control_plant, station = hybrid_force_run.build_controlled_diagram(scenario, sensing)
    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    plant = station.GetSubsystemByName("plant")
    plant.SetPositions(plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()), q_rest)
    return simulator, control_plant  # the control plant kept alive with the simulator


def timed(make, duration: float, slice_duration: float) -> dict[str, list[float]]:
    """{"cpu": ..., "wall": ...}: the simulating thread's CPU time and the wall time (s) of each `slice_duration`
    slice of simulating `duration` from t = 0 (`benchmarks._common.slice_times`)."""
    built = make()
    simulator = built[0] if isinstance(built, tuple) else built
    simulator.Initialize()
    return slice_times(simulator, duration, slice_duration)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--duration", type=float, default=None, help="simulated s (default: the whole schedule)")
    parser.add_argument(
        "--clock", choices=("cpu", "wall"), default="cpu", help="the simulating thread's CPU time or the wall time"
    )
    parser.add_argument("--slice", type=float, default=SLICE, help="simulated seconds per timed slice")
    args = parser.parse_args()
    scenario = hybrid_force_run.with_contact_schedule(load_scenario(data=hybrid_force_run.DEFAULT_SCENARIO))
    duration = scenario.duration if args.duration is None else args.duration
    q_rest, _ = hybrid_force_run.rest_state(scenario)
    at_rest = dc.replace(scenario, estimator=dc.replace(scenario.estimator, inertia="none"))  # the IMU's cost
    instant = dc.replace(scenario, imu=dc.replace(scenario.imu, accelerometer_sampling="instant"))  # the v̇ port
    log, _ = hybrid_force_run.simulate(scenario, "flexdrake", quiet=True)  # the run the replay follows
    contact = replay_contact(scenario, q_rest, log)
    cases = {
        "bare plant (C++ PID hold, no contact, no sensing)": lambda: bare_plant(scenario, q_rest),
        "the scene alone (+ table and probe geometry, no contact; information)": lambda: bare_plant(
            scenario, q_rest, scene=True
        ),
        "flexdrake run (main job)": lambda: controlled(scenario, "flexdrake", q_rest),
        "baseline run (main job)": lambda: controlled(scenario, "baseline", q_rest),
        "flexdrake run, inertia none (no IMU; information)": lambda: controlled(at_rest, "flexdrake", q_rest),
        "flexdrake run, instant accelerometer (the plant's v̇ port; information)": lambda: controlled(
            instant, "flexdrake", q_rest
        ),
        "the main job's plant work, C++ only (its motion and contacts replayed; information)": lambda: bare_plant(
            scenario, q_rest, scene=True, replay=log
        ),
    }
    replay = next(k for k in cases if "replayed" in k)
    times: dict[str, dict[str, list[list[float]]]] = {k: {"cpu": [], "wall": []} for k in cases}  # [repeat][slice]
    order = random.Random(0)  # seeded: the same orders in every run of the benchmark
    for _ in range(args.repeats):
        labels = list(cases)
        order.shuffle(labels)  # a new order each repeat: no case always follows the same one
        for label in labels:
            for clock, seconds in timed(cases[label], duration, args.slice).items():
                times[label][clock].append(seconds)
    # Each slice's best over the repeats, summed (the verdict's), and the best whole run (information).
    best = {c: {k: float(np.min(v[c], axis=0).sum()) for k, v in times.items()} for c in ("cpu", "wall")}
    whole = {c: {k: float(np.min(np.sum(v[c], axis=1))) for k, v in times.items()} for c in ("cpu", "wall")}
    bare = {clock: b[next(iter(cases))] for clock, b in best.items()}
    bare_whole = whole[args.clock][next(iter(cases))]
    rows, out = [], []
    for label in cases:
        t = best[args.clock][label]
        ratio = bare[args.clock] / t
        ratio_whole = bare_whole / whole[args.clock][label]
        target = TARGET if label == "flexdrake run (main job)" else None
        verdict = "" if target is None else ("pass" if ratio >= target else "FAIL")
        rows.append([label, duration / t, f"{100 * ratio:.1f} %", f"{100 * ratio_whole:.1f} %",
                     f"{100 * bare['wall'] / best['wall'][label]:.1f} %", f"{100 * best[args.clock][replay] / t:.1f} %",
                     "" if target is None else "≥ 30 %", verdict])  # fmt: skip
        out.append({"label": label, "real_time_factor": duration / t,
                    "real_time_factor_wall": duration / best["wall"][label],
                    "cpu_s": [float(np.sum(r)) for r in times[label]["cpu"]],
                    "wall_s": [float(np.sum(r)) for r in times[label]["wall"]],
                    "cpu_s_per_slice": times[label]["cpu"], "speed_vs_bare": ratio,
                    "speed_vs_bare_best_whole_run": ratio_whole,
                    "speed_vs_bare_wall": bare["wall"] / best["wall"][label],
                    "speed_vs_replay": best[args.clock][replay] / t, "target": target,
                    "target_met": None if target is None else bool(ratio >= target)})  # fmt: skip
    print_table(
        f"Main job vs its bare plant ({scenario.link.joint_placement} N={scenario.link.num_segments}, {duration:g} s "
        f"simulated, {args.repeats} interleaved repeats, best per {args.slice:g} s slice, {args.clock} time)",
        [
            "case",
            f"simulated s per {args.clock} s",
            "speed vs bare",
            "(best whole run)",
            "(wall time)",
            "vs C++ replay",
            "target",
            "",
        ],
        rows,
    )
    print(
        f"replay vs run: in contact {contact['replay_contact_s']:.2f} s vs {contact['run_contact_s']:.2f} s, mean "
        f"normal force {contact['replay_mean_normal_force_N'] or 0:.2f} N vs {contact['run_mean_normal_force_N']:.2f} N"
    )
    write_json(
        "loop",
        {
            "benchmark": "loop",
            "description": "the main job's flexdrake run (station + controller + schedule + loggers) against its "
            "bare plant held by a C++ PidController, no contact, no sensing; interleaved",
            "drake_version": importlib.metadata.version("drake"),
            "cpu_count": os.cpu_count(),
            "duration": duration,
            "repeats": args.repeats,
            "clock": args.clock,
            "slice": args.slice,
            "cases": out,
            "replay_contact": contact,
            "target_met": next(c["target_met"] for c in out if c["target"] is not None),
        },
    )


if __name__ == "__main__":
    main()
