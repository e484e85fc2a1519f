"""Scenarios: one YAML document describes a whole run (arm, link, gauges, plant, controller, schedule, outputs).

Every dataclass here loads with `pydrake.common.yaml.yaml_load_typed`; defaults are layered: the dataclass defaults,
then an optional `base` document, then the scenario's own keys (`load_scenario`). Loading never mutates the caller's
objects. (No `from __future__ import annotations` here: the YAML loader reads the field types at run time.)
"""

import copy
import dataclasses as dc
import typing
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_load, yaml_load_typed
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import SimulatorConfig
from pydrake.visualization import VisualizationConfig

from flexdrake.control.contour_follower import ContourFollowingConfig
from flexdrake.control.hybrid_controller import HybridControllerGains
from flexdrake.control.task_schedule import TaskSchedule
from flexdrake.core.atomic_output import FOLDER_NAME_RULE, folder_name_problem
from flexdrake.core.checks import is_finite_real
from flexdrake.core.estimator_config import EstimatorConfig
from flexdrake.core.params import FlexibleLinkParams
from flexdrake.core.resources import resolve_path
from flexdrake.sim.imu import ImuNoiseConfig, accelerometer_sampling_problem, imu_noise_problem
from flexdrake.sim.loads import LoadStep
from flexdrake.sim.simulated_link import NODE_JOINTS
from flexdrake.sim.strain_gauges import GaugeNoiseConfig
from flexdrake.station.schema_check import check_against_schema

__all__ = [
    "ArmConfig",
    "EstimatorConfig",
    "LinkConfig",
    "RecordingConfig",
    "Scenario",
    "TableConfig",
    "load_scenario",
]


MAX_NUM_SEGMENTS = 100
"""The most lumped segments a scenario may ask for (300 joints; 5000 runs out of memory in the mass matrix)."""
MIN_FRAME_PERIOD = 1.0 / 240.0
"""s: the shortest recording frame period."""


def _check_vector(key: str, value: object, size: int | None) -> None:
    """Raises ValueError unless `value` is a list of `size` (any, if None) finite real numbers."""
    items = value if isinstance(value, (list, tuple)) else None
    if items is None or (size is not None and len(items) != size) or not all(is_finite_real(v) for v in items):
        expected = f"{size} finite numbers" if size is not None else "a list of finite numbers"
        raise ValueError(f"Scenario: {key}={value!r}; expected {expected}")


def _check_positive(key: str, value: object, *, allow_zero: bool = False) -> None:
    if not (is_finite_real(value) and (value >= 0 if allow_zero else value > 0)):
        raise ValueError(
            f"Scenario: {key}={value!r}; expected a finite {'non-negative' if allow_zero else 'positive'} number"
        )


def _check_pose(key: str, value: object) -> None:
    """Raises ValueError unless `value` is a deterministic `pydrake.common.schema.Transform` with a finite pose."""
    if not isinstance(value, Transform):
        raise ValueError(f"Scenario: {key}={value!r}; expected a pose {{translation: [x, y, z], rotation: !Rpy ...}}")
    if value.base_frame:
        raise ValueError(f"Scenario: {key}.base_frame={value.base_frame!r}; the frame is implied by the key, omit it")
    if not value.IsDeterministic():
        raise ValueError(f"Scenario: {key} is random; give a fixed pose (sweeps vary keys, see flexdrake sweep)")
    X = value.GetDeterministicValue().GetAsMatrix34()
    if not np.all(np.isfinite(X)):
        raise ValueError(f"Scenario: {key}={value!r}; expected a finite translation (m) and rotation")


def _pose(xyz: list[float], rpy_deg: list[float]) -> Transform:
    return Transform(RigidTransform(RollPitchYaw(np.radians(rpy_deg)), np.asarray(xyz, dtype=float)))


@dc.dataclass
class ArmConfig:
    """The rigid arm."""

    model: str = "package://flexdrake/ur5e/ur5e.urdf"
    """URDF/SDF of the arm (a `package://` URL or a file path); one model instance with actuated joints."""
    name: str = "ur5e"
    """Model instance name; station ports are `{name}.actuation` and `{name}.state`."""
    base_frame: str = "base_link"
    """Frame of the arm welded to the world."""
    flange_frame: str = "flange"
    """Frame of the arm to which the link's base {C0} is fixed."""
    X_WB: Transform = dc.field(default_factory=Transform)
    """Pose of the arm base in the world."""
    initial_flange_pose: Transform | None = None
    """If given, the initial joint positions are solved for this flange pose (from `q0`); else `q0` is used."""
    q0: list[float] = dc.field(default_factory=lambda: [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0])
    """Initial joint positions (rad), and the IK seed."""


@dc.dataclass
class LinkConfig:
    """The flexible link: its parameter file and its simulation model."""

    file: str = "package://flexdrake/links/paper_link.yaml"
    """Link parameter file: a `package://flexdrake/...` URL (a shipped file) or a file path."""
    num_segments: int = 5
    """Joint nodes N of the simulated link (`AddFlexibleLink`'s default: Gauss–Legendre joints, N = 5, the smallest
    that meets every accuracy target of benchmarks/bench_link_accuracy.py; docs/simulation.md, section 1)."""
    joint_placement: str = "gauss"
    """Where the lumped link's joints sit: "gauss" (Gauss–Legendre nodes, the default) or "midpoint" (segment
    midpoints; needs ~20 segments for the same accuracy, docs/simulation.md section 1)."""
    node_joint: str = "ball"
    """How each node's three rotations are built (`AddFlexibleLink`'s `node_joint`): "ball" (one `BallRpyJoint` with
    gimbal springs, the default: the held arm ~9 % faster) or "revolute" (three `RevoluteJoint`s with springs); the
    same statics and vibration (docs/simulation.md section 1)."""
    damping_ratio: float | None = None
    """First-mode damping ratio of the simulated link; None: 3 %, raised to 1.25 × the smallest stable value where
    3 % would be unstable (a shorter or stiffer link, a longer time step), with a warning that says so."""
    X_FC0: Transform = dc.field(default_factory=lambda: _pose([0.0, 0.0, 0.02], [0.0, -90.0, 0.0]))
    """Pose of the link base {C0} in the flange frame (default: link axis along the flange's z, 2 cm adapter)."""
    probe_radius: float | None = 0.01
    """Radius of the collision sphere at the endpoint (m); None for no probe."""
    probe_friction: float = 0.2
    """Coulomb friction coefficient of the probe (combined with the table's by Drake's rule)."""

    def load_params(self) -> FlexibleLinkParams:
        return FlexibleLinkParams.from_yaml(resolve_path(self.file))


@dc.dataclass
class TableConfig:
    """A table to push against."""

    enabled: bool = False
    X_WT: Transform = dc.field(default_factory=Transform)
    """Pose of the surface frame S in the world: on the surface, z along its outward normal (a rotation tilts it)."""
    shape: str = "box"
    """"box": the 1.0 x 1.2 x 0.05 m table top, its top face's centre at S; "cylinder": a cylinder of
    `cylinder_radius`, 1.0 m long, its axis along S's x and its highest line through S's origin (a curved surface:
    sliding along S's y, the normal turns by y / radius)."""
    cylinder_radius: float = 0.3
    """Radius of the "cylinder" surface (m)."""
    stiffness: float | None = None
    """Point-contact stiffness of the surface (N/m, in series with the probe's 2e5 N/m); None: the table's 1e6
    (rigid next to the probe). E.g. 2e4 is a compliant surface (≈ 18 kN/m in series: 0.55 mm under 10 N)."""
    dissipation: float = 5.0
    """Hunt–Crossley dissipation of the surface (s/m)."""
    friction: float = 0.5
    """Coulomb friction coefficient of the surface (static = dynamic; combined with the probe's by Drake's rule)."""

    def is_plain_table(self) -> bool:
        """True if this is table.sdf as shipped (a box with its own contact properties)."""
        return self.shape == "box" and self.stiffness is None and self.dissipation == 5.0 and self.friction == 0.5


@dc.dataclass
class RecordingConfig:
    """How the Meshcat recording (`recording.html`) shows a run; Drake's own drawing settings are `visualization`."""

    camera_position: list[float] | None = None
    """Where the camera is, in the world (m); None: framed on the link at the start (beside it, above, looking at
    its middle from 1.3 link lengths away)."""
    camera_target: list[float] | None = None
    """The point the camera looks at and orbits about, in the world (m); None: the link's middle at the start."""
    ghost_deflection_scale: float = 1.0
    """The estimated-shape ghost's deflection from straight, multiplied by this: 1 draws the estimate as it is (on
    the simulated link where it is right); e.g. 10 makes a bend of millimetres visible (the legend says so)."""
    force_scale: float = 0.02
    """Length of the estimated force arrow per newton (m/N): 20 cm for 10 N."""
    show_world_axes: bool = False
    """Meshcat's world axes at the origin (the arm's base): x red to orange, y green to yellow, z blue."""


@dc.dataclass
class Scenario:
    """One run."""

    name: str = "scenario"
    """Scenario name; outputs go to `{output_folder}/{name}`."""
    random_seed: int = 0
    """Seeds every random draw (gauge noise): the station uses it as the gauges' seed, in place of `gauges.seed`."""
    simulation_duration: float = 5.0
    """Simulated time (s); 0 means the schedule's duration."""
    output_folder: str = "out"
    """Where runs write their results."""
    plant_config: MultibodyPlantConfig = dc.field(
        default_factory=lambda: MultibodyPlantConfig(
            time_step=1e-3, discrete_contact_approximation="lagged", use_sampled_output_ports=False
        )
    )
    """The plant: 1 ms SAP ("lagged") steps, as docs/simulation.md requires for the link. Output ports unsampled:
    each output is computed from the current state when something reads it (the step's contact solve is one cache
    entry, shared by the outputs read before a step and the step itself), instead of every output at every step;
    that makes the main simulation about 30 % faster, at the same accuracy."""
    arm: ArmConfig = dc.field(default_factory=ArmConfig)
    link: LinkConfig = dc.field(default_factory=LinkConfig)
    gauges: GaugeNoiseConfig = dc.field(default_factory=GaugeNoiseConfig)
    """The gauges' non-idealities; the station sets their `seed` from `random_seed` (a nonzero `gauges.seed` that
    differs from `random_seed` is an error)."""
    estimator: EstimatorConfig = dc.field(default_factory=EstimatorConfig)
    """The estimator's settings (the dataclass's defaults: a link at rest). The jobs' embedded scenarios compensate
    the link's inertia with the IMU at the clamp (`inertia: imu`, `imu`; docs/math.md section 3.8): the main job
    and the suite (hybrid_force) with the contact gate `inertia_contact_force: 2.0` (a tip held by a contact does not
    move with the clamp: its samples are estimated without the motion), arm_motion without it (a free tip).
    Measured: free-motion phantom force 0.69 → 0.15 N RMS (arm_motion, moving), 1.62 → 0.24 N at 21 rad/s²
    (benchmarks/bench_dynamic_wrench.py); the main job's slide unchanged (0.0545 N estimate error, 0.0132 N force
    error) at 17 % less speed (13.7 → 11.4 % of its bare plant, benchmarks/bench_loop.py: the IMU chain's C++
    systems, the body-force kernel, the gate's second estimate in contact); the suite 12/12; b_touchdown's
    rebound at impact 8 ms (on the 1 ms truth) against 7 ms at rest on 1 seed in 6 (a bounce by the suite's
    definition), 7 ms on the others. Without the gate, IMU compensation in contact reads the clamp's deceleration
    at an impact as a load (b_touchdown fails on 6 seeds of 6; the estimate from 20 ms after contact 0.45 N RMS
    against 0.16 with it)."""
    imu: ImuNoiseConfig = dc.field(default_factory=ImuNoiseConfig.mems)
    """The IMU at the clamp (read with `estimator.inertia: imu`): noise and bias per axis of Drake's ideal
    accelerometer and gyroscope. Default: a mid-range MEMS part (`ImuNoiseConfig.mems`, its numbers justified in
    `flexdrake.sim.imu`); all zeros for an ideal IMU. The station sets its `seed` from `random_seed` (a nonzero
    `imu.seed` that differs from `random_seed` is an error). `accelerometer_sampling`: "mean" (the default: each
    sample the mean over its period, as an averaging output filter gives it; simulated in the fused sensor,
    `estimator.dynamics: static`) or "instant" (Drake's `Accelerometer` at the sample's instant; what the
    separate IMU chain of `estimator.dynamics: modal` reads, so set it there unless the sample period is the
    plant's step)."""
    controller: HybridControllerGains = dc.field(default_factory=HybridControllerGains)
    contour: ContourFollowingConfig = dc.field(default_factory=ContourFollowingConfig)
    """Contour following (the reference controller turns its task frame onto the estimated surface normal)."""
    control_period: float = 2e-3
    """Period of the hybrid controller (s); 500 Hz is the UR5e's own control rate."""
    schedule: TaskSchedule = dc.field(default_factory=TaskSchedule)
    table: TableConfig = dc.field(default_factory=TableConfig)
    loads: list[LoadStep] = dc.field(default_factory=list)
    """Weights hung on the paper's extension bar at the tip, in turn (static_load); empty for none."""
    visualization: VisualizationConfig = dc.field(
        default_factory=lambda: VisualizationConfig(
            publish_period=1.0 / 32.0,
            publish_proximity=False,
            publish_inertia=False,
            publish_contacts=False,
            enable_meshcat_creation=False,
        )
    )
    """Meshcat visualisation (Drake's `VisualizationConfig`): the recording's frame period (s) is
    `publish_period` (32 frames/s); illustration geometry is drawn, collision geometry, inertias and Drake's contact
    force arrows are not (the station marks each contact point instead, and a run's recording shows the true and
    estimated forces as numbers; `publish_contacts: true` adds Drake's green double-headed arrows, 10 N per m)."""
    recording: RecordingConfig = dc.field(default_factory=RecordingConfig)
    """What the recording shows beyond Drake's drawing: the camera, the ghost's exaggeration, the arrows' scale."""
    simulator_config: SimulatorConfig = dc.field(default_factory=SimulatorConfig)
    """Drake's `SimulatorConfig` for the run (the plant is discrete, so the integrator settings do not matter;
    `target_realtime_rate` 0 runs as fast as possible)."""
    extra: dict[str, float] = dc.field(default_factory=dict)
    """Simulation-specific numbers (documented by each sims/ script)."""

    @property
    def duration(self) -> float:
        return self.simulation_duration if self.simulation_duration > 0 else self.schedule.duration

    def validate(self) -> None:
        """Raises ValueError naming the first invalid field, its value and what was expected. (The link file, the
        gauges' and the estimator's settings are checked in full by the constructors they feed.)"""
        # `name` is a folder inside `output_folder` (RunOutputs replaces it): "." or "" would be the output folder
        # itself, "../x" outside it. The rule is the one RunOutputs enforces again.
        if (problem := folder_name_problem(self.name)) is not None:
            raise ValueError(f"Scenario: name={self.name!r}; expected {FOLDER_NAME_RULE} ({problem})")
        _check_positive("simulation_duration", self.simulation_duration, allow_zero=True)
        _check_positive("control_period", self.control_period)
        _check_positive("visualization.publish_period", self.visualization.publish_period)
        self._check_recording()
        self._check_rates()
        if self.link.joint_placement not in ("gauss", "midpoint"):
            raise ValueError(
                f"Scenario: link.joint_placement={self.link.joint_placement!r}; expected 'gauss' or 'midpoint'"
            )
        if self.link.node_joint not in NODE_JOINTS:
            expected = ", ".join(map(repr, NODE_JOINTS))
            raise ValueError(f"Scenario: link.node_joint={self.link.node_joint!r}; expected one of {expected}")
        if not (isinstance(self.link.num_segments, int) and 2 <= self.link.num_segments <= MAX_NUM_SEGMENTS):
            raise ValueError(
                f"Scenario: link.num_segments={self.link.num_segments!r}; expected a whole number in "
                f"[2, {MAX_NUM_SEGMENTS}] (3 joints each; the default 5 Gauss–Legendre joints model the link to "
                "0.03 %, docs/simulation.md)"
            )
        rate = self.simulator_config.target_realtime_rate
        _check_positive("simulator_config.target_realtime_rate", rate, allow_zero=True)
        _check_vector("arm.q0", self.arm.q0, None)
        _check_pose("arm.X_WB", self.arm.X_WB)
        if self.arm.initial_flange_pose is not None:
            _check_pose("arm.initial_flange_pose", self.arm.initial_flange_pose)
        _check_pose("link.X_FC0", self.link.X_FC0)
        _check_pose("table.X_WT", self.table.X_WT)
        if self.table.shape not in ("box", "cylinder"):
            raise ValueError(f"Scenario: table.shape={self.table.shape!r}; expected 'box' or 'cylinder'")
        _check_positive("table.cylinder_radius", self.table.cylinder_radius)
        if self.table.stiffness is not None:
            _check_positive("table.stiffness", self.table.stiffness)
        _check_positive("table.dissipation", self.table.dissipation, allow_zero=True)
        _check_positive("table.friction", self.table.friction, allow_zero=True)
        if self.link.probe_radius is not None:
            _check_positive("link.probe_radius", self.link.probe_radius)
        if self.link.damping_ratio is not None:
            _check_positive("link.damping_ratio", self.link.damping_ratio)
        self.estimator.validate("Scenario: estimator")
        if (problem := imu_noise_problem(self.imu, "Scenario: imu")) is not None:
            raise ValueError(problem)
        if self.estimator.inertia == "imu":  # the station's sensing is fused for a static estimator
            problem = accelerometer_sampling_problem(
                self.imu, sample_period=self.estimator.sample_period, plant_step=self.plant_config.time_step,
                fused=self.estimator.dynamics == "static", where="Scenario: imu",
                keys=("estimator.sample_period", "plant_config.time_step", "estimator.dynamics: static"),
            )  # fmt: skip
            if problem is not None:
                raise ValueError(problem)
        if self.imu.seed not in (0, self.random_seed):
            raise ValueError(
                f"Scenario: imu.seed={self.imu.seed!r}; expected 0 or random_seed={self.random_seed!r}, which seeds "
                "the IMU (set random_seed instead)"
            )
        for key, value in self.extra.items():
            if not is_finite_real(value):
                raise ValueError(f"Scenario: extra.{key}={value!r}; expected a finite number")
        self.schedule.validate()
        self.controller.validate()
        self.contour.validate("Scenario: contour")

    def _check_recording(self) -> None:
        rec = self.recording
        _check_positive("recording.ghost_deflection_scale", rec.ghost_deflection_scale)
        _check_positive("recording.force_scale", rec.force_scale)
        for key in ("camera_position", "camera_target"):
            if getattr(rec, key) is not None:
                _check_vector(f"recording.{key}", getattr(rec, key), 3)
        if rec.camera_position is not None and rec.camera_target is not None:
            if np.allclose(rec.camera_position, rec.camera_target):
                raise ValueError(
                    f"Scenario: recording.camera_position={rec.camera_position!r} is the camera_target; expected "
                    "the camera away from the point it looks at"
                )

    def _check_rates(self) -> None:
        """The periods must be whole multiples of the plant's step (events between steps would only repeat the same
        state) and no longer than the run (a period that never comes is a setting that silently does nothing); the
        recording's frame period no shorter than 1/240 s (faster frames show nothing and only fill memory). A run
        whose duration is the schedule's, not yet known (0), is checked against it by the sims."""
        h = self.plant_config.time_step
        if not (is_finite_real(h) and 0 < h <= 0.01):
            raise ValueError(
                f"Scenario: plant_config.time_step={h!r}; expected a discrete step in (0, 0.01] s (the link needs a "
                "discrete plant; 1e-3 s is its tested step, docs/simulation.md)"
            )
        duration = self.duration
        for key, period in (
            ("estimator.sample_period", self.estimator.sample_period),
            ("control_period", self.control_period),
        ):
            steps = period / h
            if not (is_finite_real(period) and steps >= 1.0 - 1e-9 and abs(steps - round(steps)) <= 1e-6 * steps):
                raise ValueError(
                    f"Scenario: {key}={period!r}; expected a whole multiple of plant_config.time_step={h!r} s"
                )
            if duration > 0 and period > duration:
                raise ValueError(f"Scenario: {key}={period!r}; expected at most the run's duration {duration!r} s")
        frame = self.visualization.publish_period
        if frame < MIN_FRAME_PERIOD:
            raise ValueError(
                f"Scenario: visualization.publish_period={frame!r}; expected a frame period of at least 1/240 s"
            )

    def output_dir(self) -> Path:
        return Path(self.output_folder) / self.name


def load_scenario(
    *,
    filename: str | Path | None = None,
    data: str | None = None,
    scenario_name: str | None = None,
    defaults: Scenario | None = None,
) -> Scenario:
    """Loads a scenario from a YAML file or text, layered over `defaults` (or the dataclass defaults).

    With `scenario_name`, the document is a map of named scenarios and that one is loaded. The returned scenario is a
    new object; `defaults` is not modified.
    """
    if (filename is None) == (data is None):
        raise ValueError("load_scenario: give exactly one of filename= or data=")
    base = copy.deepcopy(defaults) if defaults is not None else Scenario()
    kwargs: dict[str, typing.Any] = {"schema": Scenario, "defaults": base, "child_name": scenario_name}
    if filename is not None:
        if not Path(filename).is_file():
            raise FileNotFoundError(f"load_scenario: no such file {str(filename)!r}")
        kwargs["filename"] = str(filename)
    else:
        kwargs["data"] = data
    where = repr(str(filename)) if filename is not None else "<data>"
    if scenario_name is not None:
        where += f"[{scenario_name!r}]"
    try:
        raw = yaml_load(filename=str(filename)) if filename is not None else yaml_load(data=data)
    except (RuntimeError, yaml.YAMLError) as e:  # a YAML syntax error
        mark = getattr(e, "problem_mark", None)
        detail = str(e).strip().splitlines()[0]
        if mark is not None:
            detail = f"{getattr(e, 'problem', None) or detail} at line {mark.line + 1}, column {mark.column + 1}"
        raise ValueError(f"load_scenario: {where} is not valid YAML: {detail}") from None
    if scenario_name is not None:
        if not isinstance(raw, dict) or scenario_name not in raw:
            known = sorted(raw) if isinstance(raw, dict) else []
            raise ValueError(f"load_scenario: {where}: no scenario named {scenario_name!r}; the file has {known}")
        raw = raw[scenario_name]
    check_against_schema(raw, Scenario, where=f"scenario {where}")
    try:
        scenario = yaml_load_typed(**kwargs)
    except (RuntimeError, TypeError, ValueError) as e:  # the loader's own messages: keep their first and last lines
        lines = [line.strip() for line in str(e).strip().splitlines() if line.strip()]
        detail = lines[0] if len(lines) < 2 else f"{lines[0]} ... {lines[-1]}"
        raise ValueError(f"load_scenario: {where} cannot be loaded: {detail}") from None
    if scenario_name is not None and isinstance(raw, dict) and "name" not in raw:
        # A named entry without its own `name` is called by its key, not by the defaults' name (whose outputs it
        # would otherwise overwrite).
        scenario.name = scenario_name
    scenario.validate()
    return scenario
