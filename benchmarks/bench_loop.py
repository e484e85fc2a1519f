"""The main job's flexdrake run against its bare plant (issue 11): how much the sensing and control loop costs.

Cases, interleaved in one process (the machine is shared: ratios, not absolute times):

- "bare plant": the main job's plant (the scenario's arm, link file, joint placement and segment count, plant
  config; no table, so no contact) held at the initial joint positions by Drake's C++ `PidController` (torque gains
  a triple pole at 12 rad/s scaled by each joint's inertia), no sensing;
- "flexdrake run": `station.hybrid_force_run.build_controlled_diagram(scenario, "flexdrake")` from rest, the main
  job's schedule (approach, contact, slide);
- "baseline run": the same with the rigid-link + wrist-sensor baseline (for information).

Each is timed over the same simulated span (`--duration`, from t = 0; default the whole schedule); the best of
`--repeats` counts. Target: the flexdrake run ≥ 30 % of the bare plant's speed (simulated s per wall s).

    ./run python -m benchmarks.bench_loop [--repeats 3] [--duration S]
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import time

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlant
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.controllers import PidController
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from benchmarks._common import print_table, write_json
from flexdrake.sim.models import AddTable
from flexdrake.sim.simulated_link import AddFlexibleLink
from flexdrake.station import hybrid_force_run
from flexdrake.station.flexible_arm_station import _add_arm
from flexdrake.station.scenario import load_scenario

TARGET = 0.30
BANDWIDTH = 12.0  # rad/s


def bare_plant(scenario, q_rest: np.ndarray, *, scene: bool = False) -> Simulator:
    """The scenario's arm and link, held at rest by a C++ PidController, no sensing; no table (the issue's bare
    plant), or with `scene` the main job's table and the probe's contact geometry (held above the table: no
    contact), the floor of any loop over the main job's scene."""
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
    home = builder.AddSystem(ConstantVectorSource(np.concatenate([q_arm, np.zeros(len(arm_v))])))
    builder.Connect(plant.get_state_output_port(arm), pid.get_input_port_estimated_state())
    builder.Connect(home.get_output_port(), pid.get_input_port_desired_state())
    builder.Connect(pid.get_output_port_control(), plant.get_actuation_input_port(arm))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    plant.SetPositions(plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()), q_rest)
    return simulator


def controlled(scenario, sensing: str, q_rest: np.ndarray):
    diagram, _loggers, control_plant, station = hybrid_force_run.build_controlled_diagram(scenario, sensing)
    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    plant = station.GetSubsystemByName("plant")
    plant.SetPositions(plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()), q_rest)
    return simulator, control_plant  # the control plant kept alive with the simulator


def timed(make, duration: float) -> float:
    built = make()
    simulator = built[0] if isinstance(built, tuple) else built
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--duration", type=float, default=None, help="simulated s (default: the whole schedule)")
    args = parser.parse_args()
    scenario = hybrid_force_run.with_contact_schedule(load_scenario(data=hybrid_force_run.DEFAULT_SCENARIO))
    duration = scenario.duration if args.duration is None else args.duration
    q_rest, _ = hybrid_force_run.rest_state(scenario)
    cases = {
        "bare plant (C++ PID hold, no contact, no sensing)": lambda: bare_plant(scenario, q_rest),
        "the scene alone (+ table and probe geometry, no contact; information)": lambda: bare_plant(
            scenario, q_rest, scene=True
        ),
        "flexdrake run (main job)": lambda: controlled(scenario, "flexdrake", q_rest),
        "baseline run (main job)": lambda: controlled(scenario, "baseline", q_rest),
    }
    times: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(args.repeats):
        for label, make in cases.items():
            times[label].append(timed(make, duration))
    best = {k: min(v) for k, v in times.items()}
    bare = best[next(iter(cases))]
    rows, out = [], []
    for label, t in best.items():
        ratio = bare / t
        target = TARGET if label.startswith("flexdrake") else None
        verdict = "" if target is None else ("pass" if ratio >= target else "FAIL")
        rows.append([label, duration / t, f"{100 * ratio:.1f} %", "" if target is None else "≥ 30 %", verdict])
        out.append({"label": label, "real_time_factor": duration / t, "wall_s": times[label], "speed_vs_bare": ratio,
                    "target": target, "target_met": None if target is None else bool(ratio >= target)})  # fmt: skip
    print_table(
        f"Main job vs its bare plant ({scenario.link.joint_placement} N={scenario.link.num_segments}, {duration:g} s "
        f"simulated, best of {args.repeats} interleaved)",
        ["case", "× real time", "speed vs bare", "target", ""],
        rows,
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
            "cases": out,
            "target_met": next(c["target_met"] for c in out if c["target"] is not None),
        },
    )


if __name__ == "__main__":
    main()
