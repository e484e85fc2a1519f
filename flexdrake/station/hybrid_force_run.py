"""Shared by the scripts in sims/: argument handling, the controlled diagram, logging, metrics and plots.

Each script embeds its default scenario (YAML) and can load another from a file (`--scenario`, `--scenario-name`),
layered over the embedded one: the file need only hold the keys it changes.

A run starts at rest: the arm at its initial joint positions and the link in its static equilibrium under its own
weight (`rest_state`), not straight. (Started straight, the link fell 4 mm and rang for half a second, and the
estimate, which models the link's own weight, read 2 N at t = 0: gauges reading zero strain on a link that should
be sagging. That was an initialisation defect, fixed here.)
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import typing
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder

from flexdrake.control.controller_factory import (
    FLEXDRAKE_ONLY_INPUTS,
    OPTIONAL_INPUTS,
    SCHEDULE_INPUTS,
    SENSING_INPUTS,
    ControllerFactory,
    ControllerSetup,
    make_reference_controller,
)
from flexdrake.control.task_schedule import TaskScheduleSource
from flexdrake.sim.simulated_link import SolveLinkStaticEquilibrium
from flexdrake.station.contact_tasks import contact_metrics, contact_schedule
from flexdrake.station.flexible_arm_station import (
    BuildFlexibleArmStation,
    MakeControlPlant,
    MakeFlexibleArmStation,
    initial_arm_positions,
)
from flexdrake.station.plots import plot_hybrid_force
from flexdrake.station.run_support import (
    TRUTH_POSES,
    Readout,
    RecordingOverlay,
    RunOutputs,
    SimulationDiverged,
    collect_logs,
    log_vector_ports,
    make_meshcat,
    run_record,
    scene_legend,
    simulate_with_progress,
    truth_from_logs,
    truth_log_ports,
    write_recording,
    write_summary,
)
from flexdrake.station.scenario import Scenario, load_scenario
from flexdrake.systems.primitives import PoseToVector, SpatialForceToVector, pose_logs_as_xyz_rpy

LOG_PERIOD = 4e-3  # s (250 Hz: plots and metrics; the controller and gauges run at 500 Hz)


# The main job's embedded scenario (sims/hybrid_force.py): the contact task's numbers in `extra`.
DEFAULT_SCENARIO = """
name: hybrid_force
random_seed: 7
simulation_duration: 0          # the schedule's length
output_folder: out
arm:
  initial_flange_pose: {translation: [-0.45, -0.133, 0.45], rotation: !Rpy {deg: [90, 0, -90]}}
  q0: [0.0, -1.57, 1.57, 0.0, 1.57, 0.0]
link:
  file: package://flexdrake/links/paper_link.yaml
  probe_radius: 0.01
  probe_friction: 0.2
gauges:
  white_noise_stddev: [1.0e-6]  # 1 µε, a realistic bridge + amplifier
estimator:                      # the link's inertia compensated with the clamp's IMU, but while the tip is held
  {order: second, selfweight: model, sample_period: 0.002, axial_force_prior: 5.0, strain_noise: 1.0e-6,
   inertia: imu, inertia_contact_force: 2.0}
control_period: 0.002           # 500 Hz, the UR5e's control rate; gauges and estimator run at the same rate
table:
  enabled: true
  X_WT: {translation: [-1.8, 0.0, 0.4115]}   # the surface: 3 cm below the probe's lowest point
extra:
  force_setpoint: 10.0          # N, pressed into the table
  slide_distance: 0.30          # m, along world +y
  slide_speed: 0.05             # m/s
  approach_height: 0.004        # m, where the approach stops above the contact height
schedule:
  rpy_WT: [0, 0, 0]
recording:                      # recording.html: the camera on the work (front left, above the table)
  camera_position: [-0.85, -1.55, 1.05]
  camera_target: [-1.2, 0.0, 0.35]
"""


def add_common_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scenario",
        help="scenario YAML file, layered over the script's embedded scenario (it holds only the keys it changes)",
    )
    parser.add_argument("--scenario-name", help="name of the scenario in a file that holds several")
    parser.add_argument("--duration", type=float, help="override the simulated time (s), e.g. for a smoke run")
    parser.add_argument("--output-folder", help="override the scenario's output folder")
    parser.add_argument("--quiet", action="store_true", help="no progress output")
    parser.add_argument("--no-recording", action="store_true", help="skip the Meshcat recording")
    parser.add_argument(
        "--meshcat",
        action="store_true",
        help="watch the run live in a browser: Meshcat on localhost (port 7000 up), its URL printed, the run at "
        "real time (without it, the recording's Meshcat binds an ephemeral localhost port for the run, silently)",
    )


def load(args: argparse.Namespace, default_yaml: str, extra_keys: typing.Iterable[str] = ()) -> Scenario:
    """The scenario from --scenario (layered over the embedded default) or the embedded default alone.

    `extra` may hold the keys of the embedded default's `extra` and `extra_keys`; any other key (a typo that would
    silently leave the default in force) is an error.
    """
    default = load_scenario(data=default_yaml)
    scenario = default
    if args.scenario:
        scenario = load_scenario(filename=args.scenario, scenario_name=args.scenario_name, defaults=default)
    allowed = set(default.extra) | set(extra_keys)
    unknown = sorted(set(scenario.extra) - allowed)
    if unknown:
        raise ValueError(
            f"scenario {scenario.name!r}: extra has unknown key(s) {unknown}; this simulation reads {sorted(allowed)}"
        )
    if args.output_folder:
        scenario.output_folder = args.output_folder
    if args.duration is not None:
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise ValueError(f"--duration={args.duration!r}; expected a positive time (s)")
        scenario.simulation_duration = args.duration
    return scenario


def script_main(
    argv: list[str] | None,
    *,
    description: str,
    default_yaml: str,
    run: typing.Callable[[Scenario, argparse.Namespace], dict],
    report: typing.Callable[[dict], str],
    configure: typing.Callable[[argparse.ArgumentParser], None] | None = None,
    extra_keys: typing.Iterable[str] = (),
) -> int:
    """The command line of every sim: parse, load the scenario, `run`, print `report(summary)`. `extra_keys`: the
    `extra` keys the script reads beyond those of its embedded default scenario."""
    parser = argparse.ArgumentParser(description=description)
    add_common_arguments(parser)
    if configure is not None:
        configure(parser)
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[:1] + (sys.argv[1:] if argv is None else list(argv)))
    try:
        summary = run(load(args, default_yaml, extra_keys), args)
    except (ValueError, FileNotFoundError) as e:  # the scenario's or its files' errors: one line, as argparse does
        print(f"{parser.prog}: error: {e}", file=sys.stderr)
        return 2
    except SimulationDiverged as e:
        print(f"{parser.prog}: error: {e}", file=sys.stderr)
        return 1
    print(report(summary))
    return 0


def initial_pose(scenario: Scenario) -> tuple[np.ndarray, RigidTransform]:
    """(q0, X_WC0) of the arm at the start (q0 from the IK of `initial_flange_pose` when given)."""
    plant = MakeControlPlant(scenario)
    q0 = initial_arm_positions(scenario, plant)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q0)
    X_WF = plant.CalcRelativeTransform(context, plant.world_frame(), plant.GetFrameByName(scenario.arm.flange_frame))
    return q0, X_WF @ scenario.link.X_FC0.GetDeterministicValue()


def rest_state(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(q, p_WCn): the station plant's positions at rest at the start (the arm at its initial joint positions, the
    link in its static equilibrium under its own weight), and where the link's endpoint then is (world, m).

    Solved on a scratch copy of the station's plant (built from the same scenario, so its state layout is the
    station's)."""
    parts = BuildFlexibleArmStation(DiagramBuilder(), scenario)
    plant, context = parts.plant, parts.plant.CreateDefaultContext()
    SolveLinkStaticEquilibrium(plant, context, parts.link_model)
    X_WCn = plant.CalcRelativeTransform(context, plant.world_frame(), parts.link_model.endpoint_frame)
    return plant.GetPositions(context), X_WCn.translation()


def with_contact_schedule(scenario: Scenario) -> Scenario:
    """Fills an empty schedule with the main job's slide (`flexdrake.station.contact_tasks.slide_phases`: settle,
    approach, press, slide, hold, release, lift; numbers from `scenario.extra`).

    The task starts where the link's tip is at rest (`rest_state`), and lets go gently: "release" ramps the force
    setpoint down to 0 over `RELEASE_TIME` before "lift" hands the normal axis back to position control. (Lifting
    straight from 10 N stepped the commanded wrench by 13 N in one control period; the light wrist joints answered
    first, rotating the link's root tip-down, and the true contact force rose to 11.5-13 N for 5 ms before the
    probe came off: a defect of the schedule, now removed.)

    The contact task needs the probe (`link.probe_radius`) and the table (`table.enabled`); a surface that is not
    level needs `contour.enabled` (the press follows the estimated normal); anything else is rejected here, before
    any simulation."""
    return contact_schedule(scenario, "slide")


def controller_setup(scenario: Scenario, control_plant) -> ControllerSetup:
    """What a controller factory receives for `scenario` (`flexdrake.control.controller_factory`)."""
    _, X_WC0 = initial_pose(scenario)
    return ControllerSetup(
        control_plant=control_plant,
        flange_frame=control_plant.GetFrameByName(scenario.arm.flange_frame),
        X_FC0=scenario.link.X_FC0.GetDeterministicValue(),
        link=scenario.link.load_params(),
        # Task frame T: world-aligned for the undeformed link at the start (T's z is the table normal).
        X_CnT=RigidTransform(X_WC0.rotation().inverse(), np.zeros(3)),
        control_period=scenario.control_period,
        gains=scenario.controller,
        contour=scenario.contour,
        scenario=scenario,
    )


def connect_controller(builder: DiagramBuilder, station, schedule, controller, *, scenario: Scenario, sensing: str):
    """Wires `controller`'s input ports by name (the factory protocol, `flexdrake.control.controller_factory`) to
    the station's arm state, `sensing`'s estimates and the schedule, and its `actuation` to the arm.

    Raises:
        ValueError: naming an input port the protocol does not offer (for this sensing) or a missing `actuation`.
    """
    arm = scenario.arm.name
    offered = {"arm_state": station.GetOutputPort(f"{arm}.state")}
    names = SENSING_INPUTS + (FLEXDRAKE_ONLY_INPUTS if sensing == "flexdrake" else ())
    # (The vector forms exist with the fused sensor only: offered when the station has them.)
    offered |= {
        name: station.GetOutputPort(f"{sensing}.{name}") for name in names if station.HasOutputPort(f"{sensing}.{name}")
    }
    offered |= {name: schedule.GetOutputPort(name) for name in SCHEDULE_INPUTS if schedule.HasOutputPort(name)}
    for k in range(controller.num_input_ports()):
        port = controller.get_input_port(k)
        if port.get_name() in OPTIONAL_INPUTS and port.get_name() not in offered:
            continue  # e.g. the vector forms, which only the fused sensor (and a schedule without turns) offers
        if port.get_name() not in offered:
            raise ValueError(
                f"controller {controller.get_name()!r}: input port {port.get_name()!r} is not offered to controllers "
                f"with sensing {sensing!r}; expected a subset of {sorted(offered)}"
            )
        builder.Connect(offered[port.get_name()], port)
    if not controller.HasOutputPort("actuation"):
        raise ValueError(f"controller {controller.get_name()!r} has no output port 'actuation' (the arm's torques)")
    builder.Connect(controller.GetOutputPort("actuation"), station.GetInputPort(f"{arm}.actuation"))


def build_controlled_diagram(
    scenario: Scenario,
    sensing: str,
    meshcat=None,
    *,
    controller_factory: ControllerFactory | None = None,
    truth: str = "ports",
):
    """Station + a controller (from `controller_factory`, default the reference hybrid controller) fed by `sensing`
    ("flexdrake" or "baseline") + schedule + loggers. `truth`: the station's (`MakeFlexibleArmStation`); with
    "ports" the logs carry the C++ ports the truth is computed from after the run (`run_support.truth_log_ports`,
    which `simulate` turns into `X_WCn_true`, `X_WCn_true_at_gauges`, `contact_force_W` and `in_contact` by
    `run_support.truth_from_logs`)."""
    builder = DiagramBuilder()
    # The station builds only the sensing this run reads (the baseline run does not pay for flexdrake's chain).
    # (A recording draws flexdrake's estimate, ghost and arrow, so a recorded baseline run builds both sensings.)
    estimates = sensing if meshcat is None else "both"
    station = builder.AddNamedSystem(
        "station", MakeFlexibleArmStation(scenario, meshcat, estimates=estimates, truth=truth)
    )
    control_plant = MakeControlPlant(scenario)
    factory = make_reference_controller if controller_factory is None else controller_factory
    controller = factory(controller_setup(scenario, control_plant))
    controller.set_name("controller")
    builder.AddSystem(controller)
    schedule = builder.AddNamedSystem("schedule", TaskScheduleSource(scenario.schedule))
    connect_controller(builder, station, schedule, controller, scenario=scenario, sensing=sensing)
    arm = scenario.arm.name

    def pose(port):
        converter = builder.AddSystem(PoseToVector())
        builder.Connect(port, converter.get_input_port())
        return converter.get_output_port()

    def wrench(port):
        converter = builder.AddSystem(SpatialForceToVector())
        builder.Connect(port, converter.get_input_port())
        return converter.get_output_port()

    def estimate(name, convert):
        """The sensing's vector form, logged as it is (C++; a pose's [p; R] rows become [xyz, rpy] after the run,
        `simulate`), or its Drake-typed port through a converter when it has no vector form."""
        if station.HasOutputPort(f"{sensing}.{name}_vector"):
            return station.GetOutputPort(f"{sensing}.{name}_vector")
        return convert(station.GetOutputPort(f"{sensing}.{name}"))

    ports = {
        "X_WCn_est": estimate("X_WCn", pose),
        "F_Cno_W_est": estimate("F_Cno_W", wrench),
        "X_WT_desired": schedule.GetOutputPort("X_WT_desired_vector"),  # [p; R], made [xyz, rpy] by `simulate`
        "F_desired_T": schedule.GetOutputPort("F_desired_T"),
        "phase": schedule.GetOutputPort("phase"),
        "valid": station.GetOutputPort(f"{sensing}.valid"),
        "arm_state": station.GetOutputPort(f"{arm}.state"),
        "actuation": controller.GetOutputPort("actuation"),
    }
    if controller.HasOutputPort("n_W"):  # the surface normal a ContourFollower follows
        ports["n_W"] = controller.GetOutputPort("n_W")
    if sensing == "flexdrake":
        ports["strains"] = station.GetOutputPort("gauges.strains")
    # The truth (poses made [xyz, rpy] by `simulate`), with flexdrake's at its gauge instants (`truth_log_ports`).
    ports.update(truth_log_ports(builder, station, scenario, at_gauges=sensing == "flexdrake", contact=True))
    loggers = log_vector_ports(builder, ports, LOG_PERIOD)
    diagram = builder.Build()
    return diagram, loggers, control_plant, station


def simulate(
    scenario: Scenario,
    sensing: str,
    *,
    meshcat=None,
    quiet: bool = False,
    live: bool = False,
    controller_factory: ControllerFactory | None = None,
) -> tuple[dict, float]:
    """Runs one controlled simulation from rest (`rest_state`); returns (logs, real-time factor). `live`: the
    Meshcat is watched (`make_meshcat(live=True)`): shown as it runs, at real time."""
    diagram, loggers, _control_plant, station = build_controlled_diagram(
        scenario, sensing, meshcat, controller_factory=controller_factory
    )
    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    plant = station.GetSubsystemByName("plant")
    q_rest, _ = rest_state(scenario)
    plant.SetPositions(plant.GetMyMutableContextFromRoot(simulator.get_mutable_context()), q_rest)
    simulator.Initialize()
    rtf = simulate_with_progress(
        simulator,
        scenario.duration,
        label=f"{scenario.name}/{sensing}",
        state_port=station.GetOutputPort("plant.state"),
        quiet=quiet,
        meshcat=meshcat,
        fps=1.0 / scenario.visualization.publish_period,
        live=live,
    )
    log = truth_from_logs(station, collect_logs(loggers, simulator.get_context()))
    return pose_logs_as_xyz_rpy(log, ("X_WCn_est", "X_WT_desired", *TRUTH_POSES)), rtf  # logged as [p; R]


def hybrid_force_metrics(scenario: Scenario, log: dict) -> dict:
    """Metrics of one hybrid_force run (see the issue): force errors while sliding, tangential error, contact.

    The normal force is the table's push on the probe along world z (the task frame T is world-aligned, and
    `with_contact_schedule` requires a level table); its error is against the schedule's commanded press force
    (the logged F_desired_T, which ramps up during "press"). Force settling (the issue's "settling time of the force
    after first contact"): from first contact until the force last leaves a band of ±5 % of the final setpoint
    around the command, before the slide ends: the impact transient, not the schedule's ramp. Contact losses are
    counted from the press to the end of "hold" (the force then ramps down to let go).
    """
    sched = scenario.schedule
    t = log["t"]
    k_slide = sched.phase_index("slide")
    k_press = sched.phase_index("press")
    t_slide0, t_slide1 = sched.phase_start(k_slide), sched.phase_start(k_slide + 1)
    t_press0, t_lift = sched.phase_start(k_press), sched.phase_start(sched.phase_index("hold") + 1)
    t_ramp_end = t_press0 + sched.phases[k_press].force_ramp
    slide = (t >= t_slide0) & (t <= t_slide1)
    normal = log["contact_force_W"][:, 2]  # the table pushes the probe up (+z)
    commanded = -log["F_desired_T"][:, 5]  # F_desired_T is what the arm applies on the table: −z presses
    err = normal - commanded
    est_normal = log["F_Cno_W_est"][:, 5]  # F_Cno_W is on the link: its +z force is the table's push
    tangential = np.linalg.norm(log["X_WCn_true"][:, :2] - log["X_WT_desired"][:, :2], axis=1)
    contact = log["in_contact"][:, 0] > 0.5
    window = (t >= t_press0) & (t < t_lift)
    first = int(np.argmax(contact & window)) if np.any(contact & window) else None
    losses = 0
    settling = None
    if first is not None:
        during = contact[first:][(t[first:] < t_lift)]
        losses = int(np.sum(during[:-1] & ~during[1:]))
        if t_ramp_end < float(t[-1]):  # a run that ends before the command is constant (a smoke run): no value
            band = 0.05 * np.abs(commanded[np.searchsorted(t, t_ramp_end)])
            outside = np.nonzero((np.abs(err) > band) & (t >= t[first]) & (t < t_slide1))[0]
            settling = float(t[outside[-1]] - t[first]) if outside.size else 0.0

    def over_slide(values: np.ndarray, reduce) -> float | None:
        # A run shorter than the schedule (a smoke run) has no slide to measure.
        return float(reduce(values[slide])) if np.any(slide) else None

    def rms(x: np.ndarray) -> float:
        return np.sqrt(np.mean(x**2))

    scores = contact_metrics(scenario, log)
    return {
        "slide_samples": int(np.sum(slide)),
        "slide_normal_force_rms_error_N": over_slide(err, rms),
        "slide_normal_force_max_error_N": over_slide(np.abs(err), np.max),
        "slide_normal_force_mean_N": over_slide(normal, np.mean),
        "slide_estimated_vs_true_force_rms_N": over_slide(est_normal - normal, rms),
        "slide_estimated_vs_true_force_max_N": over_slide(np.abs(est_normal - normal), np.max),
        "slide_tangential_rms_error_mm": over_slide(1e3 * tangential, rms),
        "slide_tangential_max_error_mm": over_slide(1e3 * tangential, np.max),
        "estimate_valid_fraction": float(np.mean(log["valid"][:, 0] > 0.5)),
        "contact_losses": losses,
        "first_contact_time_s": float(t[first]) if first is not None else None,
        "force_settling_time_s": settling,
        # Issue 12's contact scores: the estimate while nothing touches, and in the impact window after first contact.
        "precontact_phantom_max_N": scores["precontact_phantom_max_N"],
        "after_contact_estimate_rms_N": scores["after_contact_estimate_rms_N"],
        "after_contact_estimate_max_N": scores["after_contact_estimate_max_N"],
    }


def phase_descriptions(scenario: Scenario) -> list[tuple[float, str]]:
    """(start (s), "name: what happens") of each phase of the schedule, for the recording and the plots."""
    extra = scenario.extra
    force = extra.get("force_setpoint", 10.0)
    what = {
        "settle": "at rest, the probe above the table",
        "approach": f"down to {1e3 * extra.get('approach_height', 0.004):g} mm above the table",
        "press": f"force control: 0 → {force:g} N",
        "slide": f"{100 * extra.get('slide_distance', 0.30):g} cm along +y at "
        f"{100 * extra.get('slide_speed', 0.05):g} cm/s, pressing {force:g} N",
        "hold": f"still, pressing {force:g} N",
        "release": "force setpoint ramps to 0",
        "lift": "up 5 cm, position control",
    }
    sched = scenario.schedule
    return [
        (sched.phase_start(k), f"{p.name}: {what[p.name]}" if p.name in what else p.name)
        for k, p in enumerate(sched.phases)
    ]


def mid_slide_time(scenario: Scenario) -> float:
    """The middle of the slide (s): the instant the README's picture and the browser checks show; for a schedule
    without a slide, the middle of its longest force-controlled phase (or of the run)."""
    phases = scenario.schedule.phases
    names = [p.name for p in phases]
    if "slide" in names:
        k = names.index("slide")
    else:
        pressing = [k for k, p in enumerate(phases) if any(p.force_axes)]
        if not pressing:
            return 0.5 * scenario.duration
        k = max(pressing, key=lambda j: phases[j].duration)
    return scenario.schedule.phase_start(k) + 0.5 * scenario.schedule.phases[k].duration


def recording_overlay(scenario: Scenario, log: dict, sensing: str) -> RecordingOverlay:
    """The recording's panel for a hybrid_force run: legend, phases, and the normal forces as it plays."""
    t = log["t"]
    readouts = [Readout(f"{sensing} estimate of the normal force", t, log["F_Cno_W_est"][:, 5], "N")]
    if "contact_force_W" in log:
        readouts.append(Readout("true contact force", t, log["contact_force_W"][:, 2], "N"))
    readouts.append(Readout("commanded", t, -log["F_desired_T"][:, 5], "N"))
    return RecordingOverlay(
        title=f"flexdrake · {scenario.name} · {sensing}'s estimates in the loop",
        legend=scene_legend(scenario),
        readouts=readouts,
        phases=phase_descriptions(scenario),
        notes=(
            [
                "The controller ran on the baseline's estimates (rigid link + wrist F/T); the ghost and the arrow are "
                "flexdrake's estimate, computed alongside for the picture."
            ]
            if sensing == "baseline"
            else []
        )
        + [
            "The arrow is the estimate (the table's push on the link, with the friction); the numbers are the "
            "normal (z) components. The estimator is static: it reads the strains as loads at rest, so at "
            "touch-down it shows the link ringing rather than the impact."
        ],
        highlight_time=mid_slide_time(scenario),
    )


def run_hybrid_force(
    scenario: Scenario,
    *,
    runs: list[str],
    quiet: bool = False,
    record: bool = True,
    live: bool = False,
    argv: list[str] | None = None,
    metrics: typing.Callable[[Scenario, dict], dict] | None = None,
    controller_factory: ControllerFactory | None = None,
    plots: bool = True,
) -> dict:
    """Runs `runs` (flexdrake and/or baseline), writes all outputs atomically, returns the summary. The recording
    is of the first run (flexdrake's, by default); `live` lets it be watched as it runs (`make_meshcat`); no plots
    unless `plots` (a sweep reads only the summary: they are ~15 % of a main-job run).
    `metrics(scenario, log)` scores each run (default `hybrid_force_metrics`, the main job's); `controller_factory`
    builds the controller (default the reference controller; `flexdrake.control.controller_factory`)."""
    metrics = hybrid_force_metrics if metrics is None else metrics
    started = time.perf_counter()
    summary: dict = {
        "scenario": scenario.name,
        "duration_s": scenario.duration,
        "phases": [{"name": p.name, "start_s": scenario.schedule.phase_start(k), "duration_s": p.duration}
                   for k, p in enumerate(scenario.schedule.phases)],
        "runs": {},
    }  # fmt: skip
    logs = {}
    with RunOutputs(scenario.output_dir()) as folder:
        for sensing in runs:
            meshcat = make_meshcat(live=live) if record and sensing == runs[0] else None
            start = time.perf_counter()
            log, rtf = simulate(
                scenario, sensing, meshcat=meshcat, quiet=quiet, live=live, controller_factory=controller_factory
            )
            logs[sensing] = log
            np.savez_compressed(folder / f"log_{sensing}.npz", **log)
            scores = metrics(scenario, log)
            scores["real_time_factor"] = rtf
            scores["wall_time_s"] = time.perf_counter() - start
            summary["runs"][sensing] = scores
            if meshcat is not None:
                write_recording(
                    folder,
                    meshcat,
                    recording_overlay(scenario, log, sensing),
                    fps=1.0 / scenario.visualization.publish_period,
                )
                summary["recording"] = {"of": sensing, "mid_slide_s": mid_slide_time(scenario)}
        if plots:
            plot_hybrid_force(scenario, logs, folder, phases=phase_descriptions(scenario))
        write_summary(folder, summary, record=run_record(scenario, started=started, argv=argv))
    summary["output_folder"] = str(Path(scenario.output_dir()).resolve())
    return summary


def format_hybrid_summary(summary: dict) -> str:
    rows = [
        ("RMS normal-force error while sliding (N)", "slide_normal_force_rms_error_N", "{:.3f}"),
        ("max normal-force error while sliding (N)", "slide_normal_force_max_error_N", "{:.3f}"),
        ("RMS error of the force estimate itself (N)", "slide_estimated_vs_true_force_rms_N", "{:.3f}"),
        ("RMS tangential error of the true tip (mm)", "slide_tangential_rms_error_mm", "{:.2f}"),
        ("contact losses", "contact_losses", "{}"),
        ("force settling time after first contact (s)", "force_settling_time_s", "{:.3f}"),
        ("real-time factor", "real_time_factor", "{:.2f}"),
    ]
    runs = list(summary["runs"])
    width = max(len(label) for label, _, _ in rows) + 2
    lines = [" " * width + "".join(f"{r:>14s}" for r in runs)]
    for label, key, fmt in rows:
        values = [summary["runs"][r][key] for r in runs]
        lines.append(f"{label:{width}s}" + "".join(f"{'-' if v is None else fmt.format(v):>14s}" for v in values))
    lines.append(f"outputs: {summary['output_folder']}")
    return "\n".join(lines)


def run(
    scenario: Scenario,
    *,
    quiet: bool = False,
    record: bool = True,
    live: bool = False,
    argv: list[str] | None = None,
    baseline: bool = True,
    plots: bool = True,
) -> dict:
    """The main job (sims/hybrid_force.py): the contact schedule filled in (`with_contact_schedule`), then
    `run_hybrid_force` with flexdrake's estimates and, if `baseline`, the rigid-link + wrist-sensor baseline."""
    runs = ["flexdrake", "baseline"] if baseline else ["flexdrake"]
    return run_hybrid_force(
        with_contact_schedule(scenario), runs=runs, quiet=quiet, record=record, live=live, argv=argv, plots=plots
    )


EXTRA_KEYS: tuple[str, ...] = ()
"""The `extra` keys `run` reads beyond those of `DEFAULT_SCENARIO`."""
report = format_hybrid_summary
"""The text the command line prints of a summary."""
