"""Per-step cost of the sensing chain (gauges + estimator + endpoint) inside a running simulation (issues 4, 11).

The diagram: UR5e + flexible link (N = 20 midpoint segments with revolute nodes, the issue's basis,
and the default Gauss N = 5 with ball nodes) (the sims' plant: 1 ms SAP "lagged" steps, unsampled output ports),
the arm driven by Drake's InverseDynamicsController through a joint-space move (home → link horizontal). The same
diagram is timed in this process with the sensing systems added one by one. What a controller would read is
sampled at every step by C++ ZeroOrderHolds (`strains`; then the estimator's `X_C0Cn`, `F_Cno_C0`, `valid`; then
the endpoint's `X_WCn`, `F_Cno_W`, `J_WCn` and `valid`), so the readers add no Python work of their own. A
diagnostic row, "plumbing only", runs the full chain with the estimator's numerical core replaced by a constant
estimate: what the three systems cost with no arithmetic at all (their Python callbacks, Drake's value copies and
caches).
Cases run interleaved, `--repeats` times each, in a new seeded order in each repeat. Each run is timed in slices of
`--slice` simulated seconds; a case's cost is the sum over slices of the best time of that slice over the repeats
(the same part of the same motion in every case, each slice from its least disturbed run: robust to other load on
a shared machine). The time is the
simulating thread's CPU time (`time.thread_time`, `--clock cpu`, the default: time the thread waits for a core taken
by another tenant is not counted; the simulation is single-threaded) or the wall time (`--clock wall`); both are
kept in the JSON (`us_per_step` and `us_per_step_runs`, each repeat's sum, by the chosen clock; `us_per_step_cpu`,
`us_per_step_wall`).

The fused rows are `FlexibleLinkSensor` (one Python update per gauge sample, one compiled call with the arm's
kinematics jitted; the gauges' non-idealities applied in the same update, `gauge_bridges`) reading the plant's
state in one input (`PlantStateReadout`: the gauges' noise-free read-out K_ε x and the arm's q, v taken in its
compiled call), as the station wires it, read through the
vector ports the reference controller reads (`X_WCn_vector`, `F_Cno_W_vector`, `J_WCn_vector`, `valid`: C++ slices
of its state);
"main job's settings" is 500 Hz, selfweight "model", the axial prior, 1 µε gauge noise.

Reported: time per simulated step of each case, the increments, and the ratio (case − plant) / plant. The last
row is what the four stand-in readers cost by themselves (the same ZeroOrderHolds on C++ constant sources of the
fused rows' port sizes, in the same interleaved runs). They stand for the consumer, not the chain: a controller
reads the ports in its own update (the main job's does) and adds no such systems. So each fused row is also given
net of them, (case − plant − readers) / plant: what the sensing chain itself adds to a loop that reads its
outputs (serving the outputs from its state included: the readers on constants pay no recomputation). The targets
are judged on that net figure; the gross one is printed beside it and kept in the JSON (per case
`overhead_ratio` and `net_of_readers_ratio`, `target_met` (net) and `target_met_gross`; per target
`net_of_readers_ratio`, `ratio_with_readers`, `pass_net_of_readers`, `pass_with_readers`).
Targets (issue 11): the fused chain ≤ 15 % at the main job's settings and ≤ 20 % at 1 kHz ideal gauges, at N = 20
(the basis of the issue's figures; the N = 5 rows are reported too); ≤ 20 % with the inertial compensation
(`inertia: imu`: the station's simulated MEMS IMU at the clamp, computed in the sensor's update, and the kernel's
body-force model) at the main job's settings: the main job's 15 % plus the ≤ 5 % of the plant step that issue 12
allows the compensation. (Read at 1 kHz ideal gauges instead, ≤ 20 % would leave the compensation nothing beside
that row's own ≤ 20 %; the 1 kHz row with the IMU is reported for information.) Also reported: what the
compensation adds at each rate, the row with the IMU minus the same row without it (the main job's settings; 1 kHz
ideal with selfweight "model"), in % of the plant step beside issue 12's ≤ 5 % (judged by `bench_dynamic_wrench` on
the default link); and the numba kernel's first-run
compile time (a fresh process with an empty cache) and its load time from the cache (a fresh process).

The design's floor, per target row and segment count: what that row cannot cost less than with one Python update
per gauge sample (the design issue 11 asks for), from two twins of the row (the same diagram, the sensor built as
the station builds it: its state, event, input and output ports, the Demultiplexer behind it, the readers) and
the kernel alone. "floor (lean update)": the update reduced to what it cannot do without (read the plant's state,
take its state's view and the time, make the one compiled call on the arguments of its first real call, held):
above the target, no work on the update's Python can meet it with this kernel. "floor (update idle)": the update
does nothing (net of the readers: what Drake's event, the state handed over and the outputs re-served cost before
one line of it runs), plus the compiled call on one of the row's real samples repeated in a loop inside numba (warm
caches, no Python, no dispatch), per plant step: above the target, not even a kernel that ran in the loop as fast
as it does warm could meet it; only a faster kernel or a cheaper crossing than Drake's (JSON `floors`).

    ./run python -m benchmarks.bench_sensing [--repeats 5] [--duration 2.0] [--slice 0.1]
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses as dc
import importlib.metadata
import inspect
import math
import os
import random
import subprocess
import sys
import tempfile

import numba
import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, PortDataType, State
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource, ZeroOrderHold
from pydrake.trajectories import PiecewisePolynomial

from benchmarks._common import best_time, print_table, slice_times, write_json
from flexdrake.core import _packed_kernel
from flexdrake.core.estimator_config import EstimatorConfig
from flexdrake.core.params import FlexibleLinkParams
from flexdrake.sim.imu import ImuNoiseConfig
from flexdrake.sim.models import UR5E_HOME_Q, AddUr5e
from flexdrake.sim.simulated_link import DEFAULT_NODE_JOINT, AddFlexibleLink
from flexdrake.sim.strain_gauges import GaugeNoiseConfig, StrainGaugeArray
from flexdrake.station.scenario import Scenario
from flexdrake.station.simulated_sensing import AddSimulatedFlexibleLinkSensing
from flexdrake.systems import link_sensor
from flexdrake.systems.link_estimator import FlexibleLinkEstimator

TIME_STEP = 1e-3  # s
NUM_SEGMENTS = (20, 5)  # (N, placement): the basis (midpoint N = 20) and the default (Gauss N = 5)
PLACEMENT = {20: "midpoint", 5: "gauss"}
# The basis is the plant its figures were measured on: midpoint N = 20 with three revolute joints per node
# (a fixed yardstick: the default ball nodes make that plant's step ~15 % cheaper, which would raise every ratio
# without the sensing costing more). The N = 5 rows use the default link, ball nodes.
NODE_JOINT = {20: "revolute", 5: DEFAULT_NODE_JOINT}
X_FC0 = RigidTransform(RotationMatrix.MakeYRotation(-math.pi / 2))  # link x along the flange's z axis
Q_END = np.array([0.5, -math.pi / 2, math.pi / 2, 0.0, math.pi / 2, 0.0])  # rad: flange (and link) horizontal
BANDWIDTH = 12.0  # rad/s: PID triple pole of the arm controller, well below the link's first mode
TARGET_RATIO = 0.20  # issue 4: the separate chain at 1 kHz; issue 11: the fused chain at 1 kHz, ideal gauges
TARGET_MAIN = 0.15  # issue 11: the fused chain at the main job's settings
# issue 11: with the inertial compensation (the body-force model, the clamp's motion from an IMU), at the main job's
# settings: its 15 % plus the ≤ 5 % of the plant step that issue 12 allows the compensation.
TARGET_INERTIA = 0.20
PLANT_CONFIG = Scenario().plant_config  # the sims' plant: 1 ms SAP "lagged" steps, unsampled output ports
assert PLANT_CONFIG.time_step == TIME_STEP


@dc.dataclass(frozen=True)
class Case:
    label: str
    stage: int  # 0 plant only, 1 + gauges, 2 + estimator, 3 + endpoint, 4 fused; -1 the readers alone (subtracted)
    selfweight: str = "none"
    sample_period: float = 1e-3  # s, gauges and estimator
    null_core: bool = False  # the estimator's core replaced by a constant (diagnostic)
    noise: float = 0.0  # gauge white noise σ (strain)
    prior: float | None = 5.0  # axial_force_prior (N), EstimatorConfig's default
    target: float | None = None  # the target for this row (ratio), None if none
    inertia: str = "none"  # the body-force model's clamp motion ("imu": the station's MEMS IMU at the clamp)
    # diagnostic, the design's floor: the fused sensor built alike, its update "idle" (nothing) or "lean" (one read,
    # one compiled call: `_LeanSensorUpdate`)
    floor: str | None = None


CASES = (
    Case("plant + controller", 0),
    Case("+ gauges", 1),
    Case("+ gauges + estimator", 2),
    Case("+ gauges + estimator + endpoint", 3),
    Case("full, selfweight='model'", 3, "model"),
    Case("full, gauges at 200 Hz", 3, sample_period=5e-3),
    Case("full, plumbing only (constant core)", 3, null_core=True),
    Case("fused, 1 kHz ideal gauges", 4, target=TARGET_RATIO),
    Case("fused, 1 kHz ideal, selfweight='model'", 4, "model"),
    Case("fused, main job's settings (500 Hz, model, prior, 1 µε)", 4, "model", 2e-3, noise=1e-6, target=TARGET_MAIN),
    Case("separate, main job's settings", 3, "model", 2e-3, noise=1e-6),
    Case("fused, 1 kHz ideal, model, inertia 'imu'", 4, "model", inertia="imu"),
    Case("fused, main job's settings, inertia 'imu' (MEMS IMU)", 4, "model", 2e-3, noise=1e-6, inertia="imu",
         target=TARGET_INERTIA),
    Case("floor (update idle): 1 kHz ideal", 4, floor="idle"),
    Case("floor (lean update): 1 kHz ideal", 4, floor="lean"),
    Case("floor (update idle): main job's settings", 4, "model", 2e-3, noise=1e-6, floor="idle"),
    Case("floor (lean update): main job's settings", 4, "model", 2e-3, noise=1e-6, floor="lean"),
    Case("floor (update idle): main job's, inertia 'imu'", 4, "model", 2e-3, noise=1e-6, inertia="imu",
         floor="idle"),
    Case("floor (lean update): main job's, inertia 'imu'", 4, "model", 2e-3, noise=1e-6, inertia="imu",
         floor="lean"),
    Case("the 4 readers alone, on constant sources (subtracted: net of readers)", -1),
)  # fmt: skip


FLOOR_OF = {  # each target row: its twins (the same diagram, the sensor's update idle; the leanest update)
    "fused, 1 kHz ideal gauges": ("floor (update idle): 1 kHz ideal", "floor (lean update): 1 kHz ideal"),
    "fused, main job's settings (500 Hz, model, prior, 1 µε)": (
        "floor (update idle): main job's settings",
        "floor (lean update): main job's settings",
    ),
    "fused, main job's settings, inertia 'imu' (MEMS IMU)": (
        "floor (update idle): main job's, inertia 'imu'",
        "floor (lean update): main job's, inertia 'imu'",
    ),
}
_BY_LABEL = {case.label: case for case in CASES}
assert all(
    dc.replace(_BY_LABEL[twin], label=target, floor=None, target=_BY_LABEL[target].target) == _BY_LABEL[target]
    and _BY_LABEL[twin].floor == kind
    for target, twins in FLOOR_OF.items()
    for kind, twin in zip(("idle", "lean"), twins, strict=True)
), "a floor row differs from its target row in more than the update"


class _IdleSensorUpdate(link_sensor._SensorUpdate):
    """The fused sensor's update leaf, built as the station builds it (its state, event, input and output ports, the
    Demultiplexer behind it), whose periodic update does nothing: what the one Python crossing per gauge sample costs
    in Drake (the event, the state handed over, the outputs invalidated and re-served to the readers) before a
    single line of the update runs."""

    def _update(self, context: Context, state: State) -> None:
        pass


_PARAMETERS = tuple(inspect.signature(_packed_kernel.sensor_step_from_plant_state.py_func).parameters)
_TIME_ARGUMENT, _STEP_ARGUMENT = _PARAMETERS.index("time"), _PARAMETERS.index("estimate")


@contextlib.contextmanager
def _kernel_calls():
    """Inside it, the arguments of each call of the fused sensor's compiled call (`sensor_step_from_plant_state`,
    which runs as usual) are appended to the list it yields."""
    real = _packed_kernel.sensor_step_from_plant_state
    calls: list[list] = []

    def spy(*arguments):
        calls.append(list(arguments))
        return real(*arguments)

    _packed_kernel.sensor_step_from_plant_state = spy
    try:
        yield calls
    finally:
        _packed_kernel.sensor_step_from_plant_state = real


def _estimating_call(calls: list[list]) -> list:
    """The sample's first call, which estimates (a sample the kernel hands to the numpy path is called again with
    the numpy path's estimate given: a cheaper call)."""
    assert calls and calls[0][_STEP_ARGUMENT] == _packed_kernel.ESTIMATE, "the sample's call does not estimate"
    return calls[0]


class _LeanSensorUpdate(link_sensor._SensorUpdate):
    """The fused sensor's update leaf whose periodic update is the least the design can do per sample: read the
    plant's state, take the state's view and the time, and make the one compiled call (`sensor_step_from_plant_state`),
    its other arguments those of the real update's first call, held (the same arrays, flags and noise draws: the
    same arithmetic per sample). What is left of the real update's Python (the optional inputs' selection, the noise's
    lookup, the numpy path's test) is all it saves."""

    _arguments: list | None = None

    def _update(self, context: Context, state: State) -> None:
        if self._arguments is None:  # the real update once, its call's arguments kept
            with _kernel_calls() as calls:
                super()._update(context, state)
            self._arguments = _estimating_call(calls)
            return
        arguments = self._arguments
        arguments[0] = self._plant_state.Eval(context)
        arguments[_TIME_ARGUMENT] = context.get_time()
        arguments[-1] = state.get_mutable_discrete_state().get_mutable_value()
        _packed_kernel.sensor_step_from_plant_state(*arguments)


_FLOOR_UPDATES = {"idle": _IdleSensorUpdate, "lean": _LeanSensorUpdate}


@contextlib.contextmanager
def _sensor_updates(floor: str | None):
    """`FlexibleLinkSensor`s built inside it get the update of `floor` (`Case.floor`: "idle", "lean"; None: the
    real one)."""
    real = link_sensor._SensorUpdate
    link_sensor._SensorUpdate = real if floor is None else _FLOOR_UPDATES[floor]
    try:
        yield
    finally:
        link_sensor._SensorUpdate = real


@numba.njit
def _repeat_call(calls, arguments):
    for _ in range(calls):
        _packed_kernel.sensor_step_from_plant_state(*arguments)


HOT_CALLS = 2000


def kernel_hot_us(built: Built, sample_period: float) -> float:
    """µs per call of the fused sensor's compiled call (`sensor_step_from_plant_state`) repeated `HOT_CALLS` times
    in a loop inside numba, on the arguments of one of its updates in the running simulation (t = 0.5 s; copies:
    the simulation's buffers are not touched), best of 7: the compiled work of one sample with warm caches and no
    Python, no dispatch, no Drake around it (the same path as in the loop: the repeated instant keeps the IMU's
    previous-sample record, so the mean accelerometer's whole sample is computed at every call)."""
    simulator = Simulator(built.diagram, built.context.Clone())
    simulator.Initialize()
    simulator.AdvanceTo(0.5)
    with _kernel_calls() as calls:
        simulator.AdvanceTo(0.5 + sample_period)
    arguments = tuple(a.copy() if isinstance(a, np.ndarray) else a for a in _estimating_call(calls))
    _repeat_call(1, arguments)  # compiles the loop (the kernel itself comes from the cache)
    return best_time(lambda: _repeat_call(HOT_CALLS, arguments), repeat=7) / HOT_CALLS * 1e6


def _replace_core_by_constant(estimator: FlexibleLinkEstimator, link: FlexibleLinkParams) -> None:
    """Diagnostic: the estimator's numerical core returns a constant valid estimate (the undeformed link, zero
    wrench) without computing anything, so that the chain's remaining cost is its systems' plumbing."""
    packed = np.zeros(24)
    packed[0] = link.length
    packed[3:12] = np.eye(3).ravel()
    estimator._core.estimate_packed = lambda strains, **kwargs: (packed, 0.0)  # instance attribute: this system only


@dc.dataclass
class Built:
    diagram: Diagram
    context: Context
    control_plant: MultibodyPlant  # kept alive: the controller and the endpoint do not own it


def _add_readers(builder: DiagramBuilder, ports: list) -> None:
    """Reads `ports` [(system, port name), ...] at every step, as a sampled controller would: one C++
    ZeroOrderHold per port samples its value every `TIME_STEP` (C++ copies of the value, so the reader adds no
    Python work of its own to the cost measured)."""
    for system, name in ports:
        port = system.GetOutputPort(name)
        if port.get_data_type() == PortDataType.kVectorValued:
            hold = ZeroOrderHold(TIME_STEP, port.size())
        else:
            hold = ZeroOrderHold(TIME_STEP, port.Allocate())
        builder.AddSystem(hold)
        builder.Connect(port, hold.get_input_port())


def build(case: Case, link: FlexibleLinkParams, duration: float, num_segments: int) -> Built:
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(PLANT_CONFIG, builder)
    arm = AddUr5e(plant)
    model = AddFlexibleLink(
        plant,
        link,
        flange_frame=plant.GetFrameByName("flange", arm),
        X_FC0=X_FC0,
        num_segments=num_segments,
        joint_placement=PLACEMENT[num_segments],
        node_joint=NODE_JOINT[num_segments],
    )
    plant.Finalize()
    control_plant = MultibodyPlant(0.0)
    AddUr5e(control_plant)
    control_plant.Finalize()
    w = BANDWIDTH
    kp, ki, kd = np.full(6, 3 * w**2), np.full(6, w**3), np.full(6, 3 * w)
    controller = builder.AddSystem(InverseDynamicsController(control_plant, kp, ki, kd, False))
    move = PiecewisePolynomial.CubicShapePreserving([0.0, duration], np.column_stack([UR5E_HOME_Q, Q_END]), True)
    reference = builder.AddSystem(TrajectorySource(move, output_derivative_order=1))
    builder.Connect(plant.get_state_output_port(arm), controller.get_input_port_estimated_state())
    builder.Connect(reference.get_output_port(), controller.get_input_port_desired_state())
    builder.Connect(controller.get_output_port_control(), plant.get_actuation_input_port(arm))

    ports: list = []
    if case.stage == -1:  # what the stand-in readers cost by themselves: the fused rows' four ports' sizes
        sources = [builder.AddSystem(ConstantVectorSource(np.zeros(size))) for size in (12, 6, 36, 1)]
        ports = [(source, source.get_output_port().get_name()) for source in sources]
    elif case.stage == 1:
        gauges = StrainGaugeArray.AddToBuilder(builder=builder, plant=plant, link_model=model)
        ports = [(gauges, "strains")]
    elif case.stage == 2:
        gauges = StrainGaugeArray.AddToBuilder(builder=builder, plant=plant, link_model=model)
        estimator = FlexibleLinkEstimator.AddToBuilder(
            builder=builder,
            link=link,
            strains_port=gauges.GetOutputPort("strains"),
            config=EstimatorConfig(selfweight="none"),
        )
        ports = [(estimator, name) for name in ("X_C0Cn", "F_Cno_C0", "valid")]
    elif case.stage >= 3:
        with _sensor_updates(case.floor):
            sensing = AddSimulatedFlexibleLinkSensing(
                builder=builder,
                plant=plant,
                control_plant=control_plant,
                link_model=model,
                flange_frame=plant.GetFrameByName("flange", arm),
                gauges=GaugeNoiseConfig(white_noise_stddev=case.noise),
                estimator=EstimatorConfig(
                    selfweight=case.selfweight,
                    sample_period=case.sample_period,
                    axial_force_prior=case.prior,
                    strain_noise=case.noise or 1e-6,
                    inertia=case.inertia,
                ),
                add_baselines=False,
                fused=case.stage == 4,
                imu=ImuNoiseConfig.mems(seed=1) if case.noise else None,  # the main job's MEMS part; ideal otherwise
            ).sensing
        if case.stage == 4:  # what the reference controller reads from the fused sensor: its vector ports
            ports = [(sensing.endpoint, name) for name in ("X_WCn_vector", "F_Cno_W_vector", "J_WCn_vector")]
        else:
            ports = [(sensing.endpoint, name) for name in ("X_WCn", "F_Cno_W", "J_WCn")]
        ports.append((sensing.estimator, "valid"))
        if case.null_core:
            _replace_core_by_constant(sensing.estimator, link)
    _add_readers(builder, ports)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), arm, UR5E_HOME_Q)
    return Built(diagram, context, control_plant)


def run(built: Built, duration: float, slice_duration: float) -> dict[str, list[float]]:
    """{"wall": ..., "cpu": ...}: the wall time and this thread's CPU time of each slice of one simulation of
    `duration` (s)."""
    simulator = Simulator(built.diagram, built.context.Clone())
    simulator.Initialize()
    return slice_times(simulator, duration, slice_duration)


_COMPILE_PROBE = """
import time
import numba
import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource
from flexdrake.core.estimator_config import EstimatorConfig
from flexdrake.core.params import FlexibleLinkParams
from flexdrake.core.paper_study import paper_load_solution
from flexdrake.sim.models import UR5E_HOME_Q, AddUr5e
plant = MultibodyPlant(0.0)
AddUr5e(plant)
plant.Finalize()
link = FlexibleLinkParams.paper_link()
strains = paper_load_solution(link, 1.357).strains().ravel()
start = time.perf_counter()
from flexdrake.systems.link_sensor import FlexibleLinkSensor, PlantStateReadout
imported = time.perf_counter()
# as the station wires it: the plant's state in one input (here the arm's [q; v], a read-out K giving the strains)
x = np.concatenate([UR5E_HOME_Q, np.zeros(6)])
readout = PlantStateReadout(np.outer(strains, x) / (x @ x), np.arange(6), 6 + np.arange(6))
builder = DiagramBuilder()
sensor = builder.AddSystem(FlexibleLinkSensor(link, plant, flange_frame=plant.GetFrameByName("flange"),
    X_FC0=RigidTransform(RotationMatrix.MakeYRotation(-np.pi / 2)), config=EstimatorConfig(selfweight="model"),
    plant_state_readout=readout))
builder.Connect(builder.AddSystem(ConstantVectorSource(x)).get_output_port(), sensor.get_plant_state_input_port())
diagram = builder.Build()
ready = time.perf_counter()
diagram.ExecuteInitializationEvents(diagram.CreateDefaultContext())  # the sensor's first update
first = time.perf_counter()
context = diagram.CreateDefaultContext()
second_start = time.perf_counter()
diagram.ExecuteInitializationEvents(context)
print((imported - start) + (first - ready), time.perf_counter() - second_start)
"""


def numba_first_call() -> dict:
    """The fused sensor's first update in a fresh process (importing its module and the compiled kernels' first
    call, as the station's sensor makes it: `sensor_step_from_plant_state`, `sensor_step`, `estimate_one`,
    `flange_kinematics`): with an empty numba cache (compilation) and with the
    cache that the first run left (loading), against a second update (s)."""
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for label in ("compile_empty_cache_s", "load_from_cache_s"):
            result = subprocess.run([sys.executable, "-c", _COMPILE_PROBE], env=env, capture_output=True, text=True)
            first, second = (float(x) for x in result.stdout.split())
            out[label] = first
            out["warm_call_s"] = second
    return out


def measure(num_segments: int, link: FlexibleLinkParams, args: argparse.Namespace) -> list[dict]:
    built = [build(case, link, args.duration, num_segments) for case in CASES]
    timed: list[list[dict[str, list[float]]]] = [[] for _ in CASES]  # [case][repeat]{clock: [slice]}
    order = list(range(len(CASES)))
    shuffle = random.Random(num_segments).shuffle  # a new seeded order in each repeat: no case always follows another
    for _ in range(args.repeats):
        shuffle(order)
        for k in order:
            timed[k].append(run(built[k], args.duration, args.slice))
    steps = round(args.duration / TIME_STEP)

    def best_per_step(clock: str) -> list[float]:  # µs: per case, the sum over slices of each slice's best
        return [float(np.min([r[clock] for r in t], axis=0).sum()) / steps * 1e6 for t in timed]

    by_clock = {clock: best_per_step(clock) for clock in ("cpu", "wall")}
    per_step = by_clock[args.clock]
    runs = [[r[args.clock] for r in t] for t in timed]
    plant_cost = per_step[0]
    readers_cost = next(per_step[k] for k, c in enumerate(CASES) if c.stage == -1) - plant_cost
    rows, cases = [], []
    for k, case in enumerate(CASES):
        increment = per_step[k] - per_step[k - 1] if k and case.stage == CASES[k - 1].stage + 1 else None
        ratio = (per_step[k] - plant_cost) / plant_cost
        net = (per_step[k] - plant_cost - readers_cost) / plant_cost if case.stage == 4 else None
        judged = ratio if net is None else net
        verdict = "" if case.target is None else ("pass" if judged <= case.target else "FAIL")
        target = "" if case.target is None else f"≤ {100 * case.target:.0f} %"
        rows.append(
            [case.label, per_step[k], "" if increment is None else f"{increment:.1f}", f"{100 * ratio:.1f} %",
             "" if net is None else f"{100 * net:.1f} %", target, verdict]
        )  # fmt: skip
        cases.append(
            {
                "label": case.label,
                "num_segments": num_segments,
                "joint_placement": PLACEMENT[num_segments],
                "node_joint": NODE_JOINT[num_segments],
                "stage": case.stage,
                "fused": case.stage == 4,
                "selfweight": case.selfweight,
                "sample_period": case.sample_period,
                "gauge_noise": case.noise,
                "axial_force_prior": case.prior,
                "null_core": case.null_core,
                "inertia": case.inertia,
                "us_per_step": per_step[k],
                "us_per_step_cpu": by_clock["cpu"][k],
                "us_per_step_wall": by_clock["wall"][k],
                "us_per_step_runs": [sum(r) / steps * 1e6 for r in runs[k]],
                "overhead_ratio": ratio,
                "net_of_readers_ratio": net,
                "target_ratio": case.target,
                "target_met": None if case.target is None else bool(judged <= case.target),
                "target_met_gross": None if case.target is None else bool(ratio <= case.target),
            }
        )
    print_table(
        f"Sensing cost per 1 ms step, UR5e + {PLACEMENT[num_segments]} N={num_segments} link ({args.repeats} runs "
        f"of {args.duration} s interleaved, best per {args.slice} s slice, {args.clock} time)",
        ["case", "µs/step", "increment µs", "vs plant", "net of readers", "target", ""],
        rows,
    )
    return cases, floors(built, per_step, plant_cost, readers_cost, num_segments)


def floors(built: list[Built], per_step: list[float], plant: float, readers: float, num_segments: int) -> list[dict]:
    """Per target row, what it cannot cost less than in the design of one Python update per sample (µs per plant
    step, net of the readers, against the target; the row's measured cost beside them):
    - `lean_update`: its lean twin (`Case.floor` "lean": one read, one compiled call, the same kernel): the least
      any update around this kernel costs; above the target, no work on the update's Python can meet it;
    - `bound`: its idle twin (`Case.floor` "idle": the update does nothing, Drake's work around it remains) plus
      the compiled call's warm time (`kernel_hot_us`: the arithmetic with warm caches, no Python, no dispatch) per
      plant step: the least with a kernel that ran in the loop as fast as it does warm; above the target, only a
      faster kernel or a cheaper crossing than Drake's could meet it."""
    index = {case.label: k for k, case in enumerate(CASES)}
    out, rows = [], []

    def cell(us: float) -> str:  # µs per plant step and its share of the plant step
        return f"{us:.1f} ({100 * us / plant:.1f} %)"

    for label, (idle, lean) in FLOOR_OF.items():
        k = index[label]
        case = CASES[k]
        steps_per_sample = case.sample_period / TIME_STEP
        hot = kernel_hot_us(built[k], case.sample_period)
        target_us = case.target * plant
        measured_us, idle_us, lean_us = (per_step[index[row]] - plant - readers for row in (label, idle, lean))
        bound_us = idle_us + hot / steps_per_sample
        out.append(
            {
                "label": label,
                "num_segments": num_segments,
                "sample_period": case.sample_period,
                "measured_net_us_per_step": measured_us,
                "idle_update_net_us_per_step": idle_us,
                "lean_update_net_us_per_step": lean_us,
                "kernel_warm_us_per_call": hot,
                "bound_us_per_step": bound_us,
                "target_us_per_step": target_us,
                "measured_net_ratio": measured_us / plant,
                "idle_update_net_ratio": idle_us / plant,
                "lean_update_net_ratio": lean_us / plant,
                "bound_ratio": bound_us / plant,
                "target_ratio": case.target,
                "lean_update_within_target": bool(lean_us <= target_us),
                "bound_within_target": bool(bound_us <= target_us),
            }
        )
        rows.append(
            [label, cell(measured_us), cell(lean_us), cell(idle_us), f"{hot:.1f} / {steps_per_sample:.0f}",
             cell(bound_us), cell(target_us), "yes" if lean_us <= target_us else "NO",
             "yes" if bound_us <= target_us else "NO"]
        )  # fmt: skip
    print_table(
        f"The design's floor at N={num_segments} (plant step {plant:.1f} µs; µs per plant step, net of the readers)",
        ["target row", "measured", "lean update", "update idle", "kernel warm µs / steps", "idle + warm", "target",
         "lean ≤ target", "idle + warm ≤ target"],
        rows,
    )  # fmt: skip
    return out


COMPENSATION_BUDGET = 0.05  # issue 12: what the compensation may add to the sensing chain, of the plant step
COMPENSATION_PAIRS = (  # (settings, the row with the IMU, the same row without it)
    ("1 kHz ideal, selfweight 'model'", "fused, 1 kHz ideal, model, inertia 'imu'",
     "fused, 1 kHz ideal, selfweight='model'"),
    ("the main job's settings", "fused, main job's settings, inertia 'imu' (MEMS IMU)",
     "fused, main job's settings (500 Hz, model, prior, 1 µε)"),
)  # fmt: skip


def compensation_increments(cases: list[dict]) -> list[dict]:
    """What the inertial compensation adds per segment count and settings: (row with the IMU − the same row without
    it) / plant step, from `measure`'s rows (information beside issue 12's budget)."""
    rows = []
    for n in NUM_SEGMENTS:
        by_label = {c["label"]: c for c in cases if c["num_segments"] == n}
        for settings, with_imu, without in COMPENSATION_PAIRS:
            added = by_label[with_imu]["overhead_ratio"] - by_label[without]["overhead_ratio"]
            rows.append({"num_segments": n, "settings": settings, "added_fraction": added})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=5, help="runs per case, interleaved; the best counts")
    parser.add_argument("--duration", type=float, default=2.0, help="simulated seconds per run")
    parser.add_argument("--slice", type=float, default=0.1, help="simulated seconds per timed slice")
    parser.add_argument(
        "--clock", choices=("cpu", "wall"), default="cpu", help="the simulating thread's CPU time or the wall time"
    )
    args = parser.parse_args()
    link = FlexibleLinkParams.paper_link()
    numba_times = numba_first_call()
    measured = [measure(n, link, args) for n in NUM_SEGMENTS]
    cases = [c for m in measured for c in m[0]]
    floor_rows = [f for m in measured for f in m[1]]
    plant = {c["num_segments"]: c["us_per_step"] for c in cases if c["stage"] == 0}
    readers = {c["num_segments"]: c["us_per_step"] - plant[c["num_segments"]] for c in cases if c["stage"] == -1}
    print(
        f"\nnumba kernels (the fused sensor's update), fresh process: first call "
        f"{numba_times['compile_empty_cache_s']:.2f} s with an empty cache (compilation), "
        f"{1e3 * numba_times['load_from_cache_s']:.0f} ms from the cache; a warm call "
        f"{1e6 * numba_times['warm_call_s']:.0f} µs"
    )
    targets = [c for c in cases if c["target_ratio"] is not None and c["num_segments"] == NUM_SEGMENTS[0]]
    increments = compensation_increments(cases)
    for row in increments:
        print(
            f"the compensation at N={row['num_segments']}, {row['settings']}: {100 * row['added_fraction']:+.1f} % "
            f"of the plant step (issue 12's ≤ {100 * COMPENSATION_BUDGET:.0f} %, judged by bench_dynamic_wrench)"
        )
    print(", ".join(f"the four readers alone at N={n}: {readers[n]:.1f} µs per step" for n in NUM_SEGMENTS))
    for c in targets:
        net = c["net_of_readers_ratio"]
        judged = (
            f"{100 * c['overhead_ratio']:.1f} %"
            if net is None
            else (f"{100 * net:.1f} % net of the readers, {100 * c['overhead_ratio']:.1f} % with them")
        )
        print(
            f"{c['label']} at N={c['num_segments']}: {judged} of the plant step "
            f"(target ≤ {100 * c['target_ratio']:.0f} %: {'pass' if c['target_met'] else 'FAIL'})"
        )  # fmt: skip
    write_json(
        "sensing",
        {
            "benchmark": "sensing",
            "description": "UR5e + flexible link, InverseDynamicsController move, 1 ms SAP (lagged) step, unsampled "
            "output ports; cost of gauges + estimator + endpoint (separate) or the fused FlexibleLinkSensor (outputs "
            "read every step by four ZeroOrderHolds) relative to the plant + controller, interleaved in one process; "
            "the fused rows also net of those readers (the same holds on constant sources, measured alone), on which "
            "the targets are judged",
            "drake_version": importlib.metadata.version("drake"),
            "cpu_count": os.cpu_count(),
            "num_segments": list(NUM_SEGMENTS),
            "time_step": TIME_STEP,
            "duration": args.duration,
            "repeats": args.repeats,
            "slice": args.slice,
            "clock": args.clock,
            "numba": numba_times,
            "cases": cases,
            "targets": [
                {
                    "label": c["label"],
                    "num_segments": c["num_segments"],
                    "net_of_readers_ratio": c["net_of_readers_ratio"],
                    "ratio_with_readers": c["overhead_ratio"],
                    "target": c["target_ratio"],
                    "pass_net_of_readers": c["target_met"],
                    "pass_with_readers": c["target_met_gross"],
                }
                for c in targets
            ],
            "readers_us_per_step": {str(n): readers[n] for n in NUM_SEGMENTS},
            "floors": floor_rows,
            "compensation_increments": increments,
            "all_targets_met": all(c["target_met"] for c in targets),
            "all_targets_met_with_readers": all(c["target_met_gross"] for c in targets),
        },
    )


if __name__ == "__main__":
    main()
