"""Shared by `static_load.py` and `arm_motion.py`: the station driven by a joint-space controller, logged.

The arm follows a joint trajectory (a constant one holds it still) under Drake's `InverseDynamicsController` on the
arm-only control plant (PID in joint space, computed-torque form; the link's weight and any hanging load are
rejected by the integral term), saturated at the arm's effort limits. A run begins at rest: the link at its static
equilibrium under self-weight (not dropping from straight) and the integral already holding the link's weight (so
the arm does not sag at the start).

Gains come from `scenario.extra` (per joint, the same for every joint; computed-torque units, i.e. per unit of the
control plant's mass matrix):

- `kp` (1/s², default 2500), `kd` (1/s, default 100), `ki` (1/s³, default 20000).
"""

from __future__ import annotations

import dataclasses as dc
import sys
import time
from pathlib import Path

import numpy as np
from pydrake.math import RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import MultibodyForces
from pydrake.polynomial import Polynomial
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort
from pydrake.systems.primitives import Saturation, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

sys.path.insert(0, str(Path(__file__).resolve().parent))
from flexdrake.sim.simulated_link import SolveLinkStaticEquilibrium
from flexdrake.station.flexible_arm_station import BuildFlexibleArmStation, MakeControlPlant, MakeFlexibleArmStation
from flexdrake.station.hybrid_force_run import LOG_PERIOD
from flexdrake.station.run_support import (
    TRUTH_POSES,
    PortLogs,
    RecordingOverlay,
    collect_logs,
    log_vector_ports,
    simulate_with_progress,
    truth_from_logs,
    truth_log_ports,
    write_recording,
    write_summary,
)
from flexdrake.station.scenario import Scenario
from flexdrake.systems.primitives import PoseToVector, SpatialForceToVector, pose_logs_as_xyz_rpy

__all__ = [
    "LOG_PERIOD",
    "JointSpaceRun",
    "build_joint_space_diagram",
    "effort_utilisation",
    "gravity_W",
    "hold_trajectory",
    "poses_from_log",
    "rest_to_rest_trajectory",
    "simulate_run",
]

_DEFAULT_GAINS = {"kp": 2500.0, "kd": 100.0, "ki": 20000.0}
DEFAULT_GAIN_KEYS = tuple(_DEFAULT_GAINS)  # the `extra` keys read by `build_joint_space_diagram`


@dc.dataclass(eq=False)
class JointSpaceRun:
    """A built diagram: the station under joint-space control, with loggers."""

    diagram: Diagram
    station: Diagram
    control_plant: MultibodyPlant
    """The controller's model. Kept here on purpose: the controller does not keep it alive from Python."""
    trajectory: PiecewisePolynomial
    """Desired joint positions q_d(t) (rad)."""
    loggers: PortLogs
    gains: dict[str, float]
    """The controller's kp (1/s²), kd (1/s), ki (1/s³)."""


def hold_trajectory(q: np.ndarray) -> PiecewisePolynomial:
    """Constant joint positions (rad) for all time."""
    return PiecewisePolynomial(np.asarray(q, dtype=float).reshape(-1, 1))


def rest_to_rest_trajectory(times: np.ndarray, waypoints: np.ndarray) -> PiecewisePolynomial:
    """A C² joint trajectory through `waypoints` (K, n) at `times` (K,), at rest at both ends.

    Each segment is the quintic Hermite polynomial matching position, velocity and acceleration at its knots;
    interior knot velocities are the central difference of the neighbouring waypoints, knot accelerations are zero,
    end velocities are zero. Outside [times[0], times[-1]] it holds the end waypoints (velocity and acceleration 0).
    """
    times = np.asarray(times, dtype=float)
    q = np.asarray(waypoints, dtype=float)
    if q.ndim != 2 or q.shape[0] != times.size or times.size < 2 or np.any(np.diff(times) <= 0):
        raise ValueError(
            f"rest_to_rest_trajectory: times {times.shape} must be increasing and match waypoints {q.shape} (K, n)"
        )
    v = np.zeros_like(q)
    v[1:-1] = (q[2:] - q[:-2]) / (times[2:] - times[:-2])[:, None]
    segments = []
    for k in range(times.size - 1):
        h = times[k + 1] - times[k]
        dq, v0, v1 = q[k + 1] - q[k], v[k] * h, v[k + 1] * h
        # Quintic in τ = (t - t_k)/h with zero knot accelerations: c3, c4, c5 from the end conditions.
        c3 = 10 * dq - 6 * v0 - 4 * v1
        c4 = -15 * dq + 8 * v0 + 7 * v1
        c5 = 6 * dq - 3 * v0 - 3 * v1
        coeffs = np.stack([q[k], v0, 0 * dq, c3, c4, c5], axis=1) / h ** np.arange(6)[None, :]
        segments.append(np.array([[Polynomial(c)] for c in coeffs]))
    return PiecewisePolynomial(segments, list(times))


def _static_equilibrium(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(q, τ_hold): the station plant's q with the arm at its initial q and the link at rest under self-weight, and
    the arm's joint torques that hold that configuration still (its own weight and the link's).

    Solved on a scratch copy of the station's plant (built from the same scenario, so its state layout is the
    station's).
    """
    parts = BuildFlexibleArmStation(DiagramBuilder(), scenario)
    plant, context = parts.plant, parts.plant.CreateDefaultContext()
    SolveLinkStaticEquilibrium(plant, context, parts.link_model)
    forces = MultibodyForces(plant)
    plant.CalcForceElementsContribution(context, forces)
    tau = plant.CalcInverseDynamics(context, np.zeros(plant.num_velocities()), forces)
    return plant.GetPositions(context), plant.GetVelocitiesFromArray(parts.arm, tau)


def _effort_limits(plant: MultibodyPlant) -> np.ndarray:
    """The actuators' effort limits (N·m), in actuator order."""
    return np.array([plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices()])


def build_joint_space_diagram(
    scenario: Scenario, trajectory: PiecewisePolynomial, *, meshcat=None, log_period: float = LOG_PERIOD
) -> JointSpaceRun:
    """Station + InverseDynamicsController tracking `trajectory` + loggers of every signal the sims plot.

    Logged (names of `simulate_run`'s log): poses as [x, y, z, roll, pitch, yaw] (m, rad) — `X_WCn_true`,
    `X_WCn_est`, `X_WCn_baseline`, `X_WC0`, `X_C0Cn_est`; wrenches as [torque; force] (N·m, N) — `F_Cno_Cn_est`,
    `F_Cno_C0_est`, `F_Cno_W_est`, `F_Cno_W_baseline`; `strains`, `gravity_C0` (the estimator's, m/s²),
    `strains_true`, `valid`, `arm_state`,
    `q_desired` ([q_d; v_d]), `actuation` (after saturation), and `load_mass` (kg) when the scenario hangs weights.
    flexdrake's estimates are logged from the fused sensor's vector ports (no Python per log sample); the poses among
    them are recorded as [p; R] and converted to the layout above when `simulate_run` collects the logs. The station
    is built with `truth="ports"`: the truth (`X_WCn_true`, and `X_WCn_true_at_gauges`, the truth of flexdrake's
    gauge instants) is computed by `simulate_run` from the logged plant state (`run_support.truth_from_logs`).
    """
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeFlexibleArmStation(scenario, meshcat, truth="ports"))
    control_plant = MakeControlPlant(scenario)
    n = control_plant.num_positions()
    if trajectory.rows() != n:
        raise ValueError(f"build_joint_space_diagram: trajectory has {trajectory.rows()} rows; the arm has {n} joints")
    gains = {key: scenario.extra.get(key, value) for key, value in _DEFAULT_GAINS.items()}
    controller = builder.AddNamedSystem(
        "controller",
        InverseDynamicsController(
            control_plant,
            kp=np.full(n, gains["kp"]),
            ki=np.full(n, gains["ki"]),
            kd=np.full(n, gains["kd"]),
            has_reference_acceleration=True,
        ),
    )
    limits = _effort_limits(control_plant)
    if not np.allclose(control_plant.MakeActuationMatrix(), np.eye(n)):
        raise ValueError("build_joint_space_diagram: the arm's actuators must drive its joints one to one, in order")
    saturation = builder.AddNamedSystem("effort_limits", Saturation(-limits, limits))
    desired_state = builder.AddNamedSystem("q_desired", TrajectorySource(trajectory, output_derivative_order=1))
    desired_acceleration = builder.AddNamedSystem("vdot_desired", TrajectorySource(trajectory.derivative(2)))
    arm = scenario.arm.name
    builder.Connect(station.GetOutputPort(f"{arm}.state"), controller.get_input_port_estimated_state())
    builder.Connect(desired_state.get_output_port(), controller.get_input_port_desired_state())
    builder.Connect(desired_acceleration.get_output_port(), controller.get_input_port_desired_acceleration())
    builder.Connect(controller.get_output_port_control(), saturation.get_input_port())
    builder.Connect(saturation.get_output_port(), station.GetInputPort(f"{arm}.actuation"))

    def converted(system, port_name: str) -> OutputPort:
        converter = builder.AddSystem(system)
        builder.Connect(station.GetOutputPort(port_name), converter.get_input_port())
        return converter.get_output_port()

    def estimate(system, port_name: str) -> OutputPort:
        """flexdrake's vector form, logged as it is (C++; poses as [p; R] rows, made [xyz, rpy] after the run by
        `simulate_run`), or the Drake-typed port through `system` (the modal estimator has no vector forms)."""
        if station.HasOutputPort(f"{port_name}_vector"):
            return station.GetOutputPort(f"{port_name}_vector")
        return converted(system, port_name)

    ports = {
        "X_WCn_est": estimate(PoseToVector(), "flexdrake.X_WCn"),
        "X_WCn_baseline": converted(PoseToVector(), "baseline.X_WCn"),
        "X_WC0": estimate(PoseToVector(), "flexdrake.X_WC0"),
        "X_C0Cn_est": estimate(PoseToVector(), "flexdrake.X_C0Cn"),
        "F_Cno_Cn_est": estimate(SpatialForceToVector(), "flexdrake.F_Cno_Cn"),
        "F_Cno_C0_est": estimate(SpatialForceToVector(), "flexdrake.F_Cno_C0"),
        "F_Cno_W_est": estimate(SpatialForceToVector(), "flexdrake.F_Cno_W"),
        "F_Cno_W_baseline": converted(SpatialForceToVector(), "baseline.F_Cno_W"),
        "strains": station.GetOutputPort("gauges.strains"),
        "gravity_C0": station.GetOutputPort("flexdrake.gravity_C0"),
        "strains_true": station.GetOutputPort("gauges.strains_true"),
        "valid": station.GetOutputPort("flexdrake.valid"),
        "arm_state": station.GetOutputPort(f"{arm}.state"),
        "q_desired": desired_state.get_output_port(),
        "actuation": saturation.get_output_port(),
    }
    if scenario.loads:
        ports["load_mass"] = station.GetOutputPort("loads.mass")
    # The truth (poses made [xyz, rpy] by `simulate_run`), with flexdrake's at its gauge instants (`truth_log_ports`).
    ports.update(truth_log_ports(builder, station, scenario, at_gauges=True, contact=False))
    loggers = log_vector_ports(builder, ports, log_period)
    diagram = builder.Build()
    diagram.set_name(f"joint_space[{scenario.name}]")
    return JointSpaceRun(
        diagram=diagram,
        station=station,
        control_plant=control_plant,
        trajectory=trajectory,
        loggers=loggers,
        gains=gains,
    )


def _warm_start_integral(run: JointSpaceRun, root_context, tau_hold: np.ndarray) -> None:
    """Sets the controller's integral so that it starts holding what its model leaves out (the link's weight).

    The controller commands τ = M(q)(q̈_d + kp e + kd ė + ki ∫e) + τ_ID,model(q, v); at rest at q_d its integral
    must supply τ_hold − τ_ID,model(q, 0). Without this the arm sags at the start and sets the link swinging.
    """
    controller = run.diagram.GetSubsystemByName("controller")
    ki = run.gains["ki"]
    if ki == 0.0:
        return
    plant, context = run.control_plant, run.control_plant.CreateDefaultContext()
    plant.SetPositions(context, run.trajectory.value(run.trajectory.start_time()).ravel())
    tau_model = plant.CalcInverseDynamics(context, np.zeros(plant.num_velocities()), MultibodyForces(plant))
    tau_model -= plant.CalcGravityGeneralizedForces(context)
    z0 = np.linalg.solve(plant.CalcMassMatrix(context), tau_hold - tau_model) / ki
    controller.GetMyMutableContextFromRoot(root_context).SetContinuousState(z0)


def simulate_run(
    run: JointSpaceRun, scenario: Scenario, *, meshcat=None, quiet: bool = False, live: bool = False
) -> tuple[dict[str, np.ndarray], float]:
    """Simulates `run` for the scenario's duration from the link's static equilibrium; returns (logs, real-time
    factor). With `meshcat`, records the run and publishes the recording (for `meshcat.StaticHtml()`); `live`: the
    Meshcat is watched (`make_meshcat(live=True)`), shown as it runs, at real time."""
    simulator = Simulator(run.diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    context = simulator.get_mutable_context()
    plant = run.station.GetSubsystemByName("plant")
    plant_context = plant.GetMyMutableContextFromRoot(context)
    q, tau_hold = _static_equilibrium(scenario)
    if q.size != plant.num_positions():
        raise RuntimeError("simulate_run: the scratch plant does not match the station's plant")
    plant.SetPositions(plant_context, q)
    _warm_start_integral(run, context, tau_hold)
    simulator.Initialize()
    rtf = simulate_with_progress(
        simulator,
        scenario.duration,
        label=scenario.name,
        state_port=run.station.GetOutputPort("plant.state"),
        quiet=quiet,
        meshcat=meshcat,
        fps=1.0 / scenario.visualization.publish_period,
        live=live,
    )
    logs = truth_from_logs(run.station, collect_logs(run.loggers, simulator.get_context()))
    return pose_logs_as_xyz_rpy(logs, ("X_WCn_est", "X_WC0", "X_C0Cn_est", *TRUTH_POSES)), rtf  # logged as [p; R]


def gravity_W(run: JointSpaceRun) -> np.ndarray:
    """The simulation plant's gravity (m/s², world), (3,)."""
    return np.asarray(run.station.GetSubsystemByName("plant").gravity_field().gravity_vector())


def effort_utilisation(run: JointSpaceRun, log: dict[str, np.ndarray]) -> np.ndarray:
    """Per joint: max |τ| / effort limit over the run (1.0 means the command saturated)."""
    return np.max(np.abs(log["actuation"]), axis=0) / _effort_limits(run.control_plant)


def poses_from_log(xyz_rpy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(p (T, 3), R (T, 3, 3)) from logged [x, y, z, roll, pitch, yaw] rows."""
    R = np.array([RollPitchYaw(row[3:]).ToRotationMatrix().matrix() for row in xyz_rpy])
    return np.asarray(xyz_rpy[:, :3]), R


def save_run(
    folder: Path,
    meshcat,
    log: dict[str, np.ndarray],
    summary: dict,
    *,
    scenario: Scenario | None = None,
    record: dict | None = None,
    overlay: RecordingOverlay | None = None,
) -> None:
    """recording.html (when recorded; with `overlay`'s panels), log.npz (every logged and derived signal) and
    summary.json (with `record`, `run_support.run_record`) into `folder`."""
    if meshcat is not None:
        fps = 32.0 if scenario is None else 1.0 / scenario.visualization.publish_period
        write_recording(folder, meshcat, overlay, fps=fps)
    np.savez_compressed(folder / "log.npz", **log)
    write_summary(folder, summary, record=record)


def run_summary(job: JointSpaceRun, scenario: Scenario, log: dict[str, np.ndarray], rtf: float, start: float) -> dict:
    """The summary entries every joint-space run reports."""
    return {
        "scenario": scenario.name,
        "duration_s": scenario.duration,
        "real_time_factor": rtf,
        "wall_time_s": time.perf_counter() - start,
        "effort_utilisation": effort_utilisation(job, log),
    }
