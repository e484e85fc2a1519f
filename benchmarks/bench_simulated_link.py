"""Speed of the simulated flexible link on the UR5e: simulated seconds per wall second (issues 3 and 11).

Two measurements, each against the same arm carrying a rigid tube of the link's mass and inertia, all in this
process, 1 ms steps, SAP "lagged", no contact. Each case is built once and simulated `--repeats` times from the same
initial state, the cases interleaved (every case once, then again, ...); the best run counts (the least disturbed
by other load on a shared machine).

1. Move (issue 3): the arm follows a 5 s joint-space move (home → link horizontal) under Drake's
   InverseDynamicsController on an arm-only control plant. Cases: the default link (`AddFlexibleLink`'s defaults,
   Gauss–Legendre joints, N = `DEFAULT_NUM_SEGMENTS`), Gauss N = 10, midpoint N = 20 (the default before issue 11)
   and N = 40, the default link with the virtual strain gauges (C++ read-out and hold at 1 kHz), and the rigid link
   and the default link without sampled output ports (the sims' configuration).
2. Hold (issue 11, "a link that needs fewer segments"): the arm held at home for `--hold-duration` s by Drake's C++
   `PidController` on the arm's state (gains: a triple pole at 12 rad/s, scaled by each joint's inertia in the
   plant), for Gauss N = 3 … 20 and midpoint N = 20 with the default node joint (a `BallRpyJoint` per node), and
   the default link with three `RevoluteJoint`s per node (`node_joint="revolute"`, the layout before), with
   unsampled output ports (the station's plant configuration, `Scenario.plant_config`) and, reported, with sampled
   ones (`MultibodyPlantConfig`'s default).
   Both rigid and flexible plants register the same contact geometry (the arm's); the flexible link's visual
   geometry costs nothing measurable.

Targets: issue 3, the default flexible arm ≥ 2× real time and ≥ 50 % of the rigid-link figure in the move;
issue 11, the default link ≥ 50 % of the rigid arm's speed in the hold (unsampled ports).

    ./run python -m benchmarks.bench_simulated_link [--repeats 5] [--hold-duration 5] [--output ...json]
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import importlib.metadata
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import RotationalInertia, SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import InverseDynamicsController, PidController
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from flexdrake.core.params import FlexibleLinkParams
from flexdrake.sim.models import UR5E_HOME_Q, AddUr5e, inertia_scaled_pid_gains
from flexdrake.sim.simulated_link import (
    DEFAULT_JOINT_PLACEMENT,
    DEFAULT_NODE_JOINT,
    DEFAULT_NUM_SEGMENTS,
    AddFlexibleLink,
)
from flexdrake.sim.strain_gauges import StrainGaugeArray

MOVE_DURATION = 5.0  # s
Q_END = np.array([0.5, -math.pi / 2, math.pi / 2, -math.pi / 2, 0.0, 0.0])  # rad: link horizontal
X_FLANGE_C0 = RigidTransform(RotationMatrix.MakeYRotation(-math.pi / 2))  # link x along the flange's z axis
CONTROL_BANDWIDTH = 12.0  # rad/s: PID triple pole, well below the link's 78 rad/s first mode
DEFAULT_OUTPUT = Path(__file__).resolve().parent / "results" / "simulated_link.json"


@dc.dataclass(frozen=True)
class Case:
    """One benchmarked configuration."""

    label: str
    num_segments: int | None  # None: rigid link
    joint_placement: str = DEFAULT_JOINT_PLACEMENT
    gauges: bool = False
    sampled_output_ports: bool = True
    hold: bool = False  # PidController hold at home instead of the InverseDynamicsController move
    node_joint: str = DEFAULT_NODE_JOINT  # AddFlexibleLink's node_joint: "ball" or "revolute"


DEFAULT_LABEL = f"default ({DEFAULT_JOINT_PLACEMENT} N={DEFAULT_NUM_SEGMENTS})"
MOVE_CASES = (
    Case("rigid link", None),
    Case("rigid link, unsampled ports", None, sampled_output_ports=False),
    Case(DEFAULT_LABEL, DEFAULT_NUM_SEGMENTS),
    Case("gauss N=10", 10, "gauss"),
    Case("midpoint N=20", 20, "midpoint"),
    Case("midpoint N=40", 40, "midpoint"),
    Case(f"{DEFAULT_LABEL} + gauges", DEFAULT_NUM_SEGMENTS, gauges=True),
    Case(f"{DEFAULT_LABEL}, unsampled ports", DEFAULT_NUM_SEGMENTS, sampled_output_ports=False),
)
HOLD_SEGMENTS = (3, 4, 5, 6, 8, 10, 20)


def hold_cases(sampled_output_ports: bool) -> tuple[Case, ...]:
    """The hold measurement: the rigid arm, Gauss N = 3 … 20 and midpoint N = 20 (the default node joint), and the
    default link with revolute nodes (the node joint's gain, interleaved)."""
    ports = "sampled" if sampled_output_ports else "unsampled"
    kw = {"sampled_output_ports": sampled_output_ports, "hold": True}
    return (
        Case(f"hold, rigid link, {ports} ports", None, **kw),
        *(Case(f"hold, gauss N={n}, {ports} ports", n, "gauss", **kw) for n in HOLD_SEGMENTS),
        Case(f"hold, midpoint N=20, {ports} ports", 20, "midpoint", **kw),
        Case(
            f"hold, gauss N={DEFAULT_NUM_SEGMENTS} revolute nodes, {ports} ports",
            DEFAULT_NUM_SEGMENTS,
            "gauss",
            node_joint="revolute",
            **kw,
        ),
    )


def _add_rigid_link(plant: MultibodyPlant, link: FlexibleLinkParams, parent) -> None:
    """The link as one rigid tube of the same mass and inertia, welded where the flexible one is clamped."""
    r2 = (link.outer_diameter**2 + link.inner_diameter**2) / 4.0
    transverse = link.mass * (3.0 * r2 + link.length**2) / 12.0
    inertia = SpatialInertia.MakeFromCentralInertia(
        link.mass, [link.length / 2, 0.0, 0.0], RotationalInertia(link.mass * r2 / 2, transverse, transverse)
    )
    body = plant.AddRigidBody("rigid_link", plant.AddModelInstance("rigid_link"), inertia)
    plant.WeldFrames(parent, body.body_frame(), X_FLANGE_C0)


def build(case: Case, link: FlexibleLinkParams) -> tuple[Diagram, MultibodyPlant, MultibodyPlant | None, Context]:
    """The arm + link diagram of `case`, its plant, the control plant (the caller must keep it alive while the
    diagram runs: the controller does not own it; None for the hold, whose PidController needs none) and the
    initial context (arm at home, link undeformed)."""
    builder = DiagramBuilder()
    config = MultibodyPlantConfig(
        time_step=1e-3, discrete_contact_approximation="lagged", use_sampled_output_ports=case.sampled_output_ports
    )
    plant, _ = AddMultibodyPlant(config, builder)
    arm = AddUr5e(plant)
    flange = plant.GetFrameByName("flange", arm)
    if case.num_segments is None:
        _add_rigid_link(plant, link, flange)
    else:
        model = AddFlexibleLink(
            plant,
            link,
            flange_frame=flange,
            X_FC0=X_FLANGE_C0,
            num_segments=case.num_segments,
            joint_placement=case.joint_placement,
            node_joint=case.node_joint,
        )
    plant.Finalize()
    if case.gauges:
        StrainGaugeArray.AddToBuilder(builder=builder, plant=plant, link_model=model)
    if case.hold:
        return _hold_at_home(builder, plant, arm)

    control_plant = MultibodyPlant(0.0)
    AddUr5e(control_plant)
    control_plant.Finalize()
    # Gains scaled by the true/model joint inertia (the arm-only model misses the link's ~60x wrist inertia).
    kp, ki, kd = inertia_scaled_pid_gains(plant, arm, control_plant, UR5E_HOME_Q, CONTROL_BANDWIDTH)
    controller = builder.AddSystem(InverseDynamicsController(control_plant, kp, ki, kd, False))
    move = PiecewisePolynomial.CubicShapePreserving([0.0, MOVE_DURATION], np.column_stack([UR5E_HOME_Q, Q_END]), True)
    reference = builder.AddSystem(TrajectorySource(move, output_derivative_order=1))
    builder.Connect(plant.get_state_output_port(arm), controller.get_input_port_estimated_state())
    builder.Connect(reference.get_output_port(), controller.get_input_port_desired_state())
    builder.Connect(controller.get_output_port_control(), plant.get_actuation_input_port(arm))
    diagram = builder.Build()
    default = diagram.CreateDefaultContext()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(default), arm, UR5E_HOME_Q)
    return diagram, plant, control_plant, default


def _hold_at_home(builder: DiagramBuilder, plant: MultibodyPlant, arm) -> tuple[Diagram, MultibodyPlant, None, Context]:
    """Closes the loop with a C++ PidController holding the arm at home (torque gains: a triple pole at
    `CONTROL_BANDWIDTH`, scaled by each joint's inertia in this plant at home, link or tube included)."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, arm, UR5E_HOME_Q)
    arm_v = [
        plant.get_joint(j).velocity_start() for j in plant.GetJointIndices(arm) if plant.get_joint(j).num_velocities()
    ]
    inertia = np.diag(plant.CalcMassMatrix(context))[arm_v]
    w = CONTROL_BANDWIDTH
    pid = builder.AddSystem(PidController(3 * w**2 * inertia, w**3 * inertia, 3 * w * inertia))
    home = builder.AddSystem(ConstantVectorSource(np.concatenate([UR5E_HOME_Q, np.zeros(len(arm_v))])))
    builder.Connect(plant.get_state_output_port(arm), pid.get_input_port_estimated_state())
    builder.Connect(home.get_output_port(), pid.get_input_port_desired_state())
    builder.Connect(pid.get_output_port_control(), plant.get_actuation_input_port(arm))
    diagram = builder.Build()
    default = diagram.CreateDefaultContext()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(default), arm, UR5E_HOME_Q)
    return diagram, plant, None, default


def time_cases(
    cases: tuple[Case, ...], link: FlexibleLinkParams, repeats: int, duration: float = MOVE_DURATION
) -> list[dict]:
    """Best simulated-seconds-per-wall-second of `repeats` runs of `duration` s, per case; the cases run
    interleaved (every case once, `repeats` times over), so that a change in the machine's load affects all alike.
    The process CPU time of the same runs is recorded too (`cpu_rate`: less sensitive to other processes)."""
    built = [build(case, link) for case in cases]  # each control plant must outlive its diagram's runs
    rates: list[list[float]] = [[] for _ in cases]
    cpu_rates: list[list[float]] = [[] for _ in cases]
    for _ in range(repeats):
        for k, (diagram, plant, _control_plant, initial) in enumerate(built):
            simulator = Simulator(diagram, initial.Clone())
            simulator.Initialize()
            start, cpu_start = time.perf_counter(), time.process_time()
            simulator.AdvanceTo(duration)
            rates[k].append(duration / (time.perf_counter() - start))
            cpu_rates[k].append(duration / max(time.process_time() - cpu_start, 1e-9))
            assert np.all(np.isfinite(plant.GetPositions(plant.GetMyContextFromRoot(simulator.get_context()))))
    return [
        {
            "label": case.label,
            "num_segments": case.num_segments,
            "joint_placement": None if case.num_segments is None else case.joint_placement,
            "node_joint": None if case.num_segments is None else case.node_joint,
            "gauges": case.gauges,
            "sampled_output_ports": case.sampled_output_ports,
            "controller": "PidController hold" if case.hold else "InverseDynamicsController move",
            "num_velocities": plant.num_velocities(),
            "realtime_rate": max(case_rates),
            "realtime_rate_runs": case_rates,
            "cpu_rate": max(case_cpu),
        }
        for case, (_, plant, _, _), case_rates, case_cpu in zip(cases, built, rates, cpu_rates, strict=True)
    ]


def _print_rows(title: str, rows: list[dict]) -> None:
    """Table with the fraction of the first (rigid) row."""
    rigid, rigid_cpu = rows[0]["realtime_rate"], rows[0]["cpu_rate"]
    print(f"\n{title}")
    print(f"{'case':52s} {'DoF':>4s} {'sim s / wall s':>15s} {'vs rigid':>9s} {'CPU: vs rigid':>14s}")
    for row in rows:
        row["fraction_of_rigid"] = row["realtime_rate"] / rigid
        row["cpu_fraction_of_rigid"] = row["cpu_rate"] / rigid_cpu
        print(
            f"{row['label']:52s} {row['num_velocities']:4d} {row['realtime_rate']:15.2f} "
            f"{row['fraction_of_rigid']:9.1%} {row['cpu_fraction_of_rigid']:14.1%}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=5, help="runs per case; the best counts")
    parser.add_argument("--hold-duration", type=float, default=5.0, help="simulated seconds of each hold run")
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT, help="JSON results file")
    args = parser.parse_args()
    link = FlexibleLinkParams.paper_link()
    rows = time_cases(MOVE_CASES, link, args.repeats)
    _print_rows("Move: InverseDynamicsController, 5 s joint-space move", rows)
    default = next(row for row in rows if row["label"] == DEFAULT_LABEL)
    # The same comparison with both plants on unsampled output ports (the sims' configuration).
    rigid_unsampled = next(row for row in rows if row["label"] == "rigid link, unsampled ports")
    default_unsampled = next(row for row in rows if row["label"] == f"{DEFAULT_LABEL}, unsampled ports")
    fraction_unsampled = default_unsampled["realtime_rate"] / rigid_unsampled["realtime_rate"]
    print(f"{DEFAULT_LABEL} vs rigid, both with unsampled ports: {fraction_unsampled:.1%}")

    hold = {}
    for sampled in (False, True):
        hold_rows = time_cases(hold_cases(sampled), link, args.repeats, args.hold_duration)
        _print_rows(
            f"Hold: PidController at home, {args.hold_duration:g} s, {'sampled' if sampled else 'unsampled'} ports",
            hold_rows,
        )
        hold["sampled" if sampled else "unsampled"] = hold_rows

    def hold_fraction(ports: str) -> float:
        label = f"hold, {DEFAULT_JOINT_PLACEMENT} N={DEFAULT_NUM_SEGMENTS}, {ports} ports"
        return next(row for row in hold[ports] if row["label"] == label)["fraction_of_rigid"]

    targets = {
        "default_at_least_2x_realtime": default["realtime_rate"] >= 2.0,
        "default_at_least_half_of_rigid": default["fraction_of_rigid"] >= 0.5,
        "default_at_least_half_of_rigid_unsampled": fraction_unsampled >= 0.5,
        "hold_default_at_least_half_of_rigid": hold_fraction("unsampled") >= 0.5,
    }
    print(
        f"\nhold, default link vs rigid arm: {hold_fraction('unsampled'):.1%} (unsampled ports, the target), "
        f"{hold_fraction('sampled'):.1%} (sampled ports, reported)"
    )
    print("targets:", ", ".join(f"{k}={'met' if v else 'MISSED'}" for k, v in targets.items()))
    result = {
        "benchmark": "simulated_link",
        "description": (
            "UR5e + link vs UR5e + rigid tube, 1 ms SAP (lagged), no contact: InverseDynamicsController 5 s "
            "joint-space move; PidController hold at home"
        ),
        "drake_version": importlib.metadata.version("drake"),
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
        "repeats": args.repeats,
        "default_link": {"joint_placement": DEFAULT_JOINT_PLACEMENT, "num_segments": DEFAULT_NUM_SEGMENTS},
        "cases": rows,
        "default_fraction_of_rigid_unsampled": fraction_unsampled,
        "hold_duration": args.hold_duration,
        "hold_cases": hold,
        "hold_default_fraction_of_rigid": {
            "unsampled": hold_fraction("unsampled"),
            "sampled": hold_fraction("sampled"),
        },
        "targets": targets,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
