"""The simulated flexible link: a lumped (pseudo-rigid-body) beam inside a MultibodyPlant.

`AddFlexibleLink` adds a `FlexibleLinkParams` link to an unfinalised, discrete MultibodyPlant as a chain of N + 1
rigid tube segments joined at N joint nodes. Each node has three rotations in series — twist about the local x
axis and bending about y and z, in the order x-y-z at even nodes and z-y-x at odd ones (see below) — each with a
spring and a viscous damping d = β k proportional to its stiffness k, β chosen so that the first bending mode of
the clamped link has `damping_ratio`. `node_joint` says how: "ball" (the default), one `BallRpyJoint` whose
roll-pitch-yaw angles are the three rotations (its frames turned for the x-y-z order) and a
`LinearBushingRollPitchYaw` whose gimbal torques are the three springs; "revolute", three `RevoluteJoint`s with a
`RevoluteSpring` each. Both have the same kinematics and spring energy as functions of the three angles, so the
same statics (to the solver's tolerance, a test) and the same vibration about the straight link; the ball costs
the plant one body and one mobilizer per node instead of three (measured: the arm held at home 9 % faster at
N = 5, docs/simulation.md section 3). A ball node has one damping coefficient for its three axes (Drake's
`BallRpyJoint`): its bending's, so its twist is damped more than β GJ (its ~560 Hz mode is overdamped either
way). Every segment has the true distributed mass and inertia of its length. Two joint placements
(`joint_layout`; docs/simulation.md, section 1, has the measured accuracy table,
`benchmarks/bench_link_accuracy.py` reproduces it):

- "gauss" (the default, N = `DEFAULT_NUM_SEGMENTS` = 5): the nodes are the N-point Gauss–Legendre nodes s_k of
  [0, L] and node k's springs are GJ/w_k and EI/w_k, w_k the Gauss weights (Σ w_k = L). The small-deflection tip
  deflection and rotation are then a Gauss quadrature of ∫M(s)(L − s)/EI ds and ∫M/EI ds, exact whenever M is a
  polynomial of degree ≤ 2N − 2 (tip force, tip moment, self-weight: exact for N ≥ 2); what remains is the
  lumping of the large-rotation terms, second order in N. N = 5 meets every accuracy target of issue 11 (tip
  ≤ 0.2 % of the deflection, rotation ≤ 0.5 %, strains ≤ 0.2 %, f₁ ≤ 0.1 %; f₂, f₃ within 5 %) at ~50 % of the
  rigid arm's simulation speed.
- "midpoint": equal segments, nodes at s_k = (k + ½) L/N (a half segment at each end), springs GJ/ds and EI/ds,
  ds = L/N. The tip deflection under a tip force is low by exactly 1/(4N²), the self-weight sag by 1/(2N²); it
  needs N ≈ 20 for the targets above. Kept as the closed-form reference of the lumping (the tests pin its biases)
  and for the earlier results made with it.

The twist is exact with either (per-node twist joints, Σ w_k = L). Three rotations in a fixed order compose to the
rotation vector θ + ½ θ_i θ_j (e_i × e_j) + …: the spurious second-order term adds up along the link to a 1/N
error in the torsion–bending coupling (p_z of the paper's loading came out 6.7 % low at N = 20 midpoint);
alternating the order from node to node cancels it pairwise (0.5 %).

Curvature read-out: κ_k = [θx, θy, θz]_k / w_k, the joint angles of node k over its weight (for small node angles
the three joint angles are the components of the relative rotation, local components, with dR/ds = R skew(κ) of
docs/math.md section 1), carried to the gauge stations by a constant matrix W (`FlexibleLinkModel.station_weights`).
"midpoint": linear interpolation between nodes, extrapolated within ds/2 of the ends
(`station_interpolation_matrix`). "gauss": `station_fit_matrix`, a fit through the N nodal values that is exact
for curvature distributions of degree ≤ N − 3 from N = 5 on (2 at N = 4, N − 1 below: always the tip loads' and
the self-weight's) and blind to the joint-order artefact (`gauss_alternating_degree`). That artefact: each joint
reads the section moment about its own axis, which the joints before it in the node have turned; for the middle
joint of a node (bend_y) the reading differs from the rod's curvature by ±½ w_k κ_x κ_z (1 + GJ/EI), second
order, with the sign of the node's joint order, so alternating from node to node. The linear interpolation
between equal midpoint segments averages it away; a plain Lagrange interpolation through the Gauss nodes would
pass it on (~5 µε in ε_y under the paper's load at N = 5).
The read-out is linear in the state: `FlexibleLinkModel.curvature_readout(plant)` is the constant matrix. Strain
= curvature × active radius per channel, channels [ε_α, ε_y, ε_z] per station, stations concatenated.

Stability (measured, docs/simulation.md section 2): the plant must be discrete and use a SAP-family contact
approximation (SAP treats joint damping implicitly and the springs explicitly; TAMSI blows up), and every joint
needs damping ≥ stiffness × time_step / 2. With d = βk for every joint, that is β ≥ h/2 whatever the joint
stiffnesses (Gauss: unequal, EI/w_k): each mode of M q̈ + βK q̇ + K q = 0 steps as v⁺ = (v − hω²q)/(1 + hβω²),
q⁺ = q + hv⁺, stable iff ω²(h² − 2hβ) < 4, so for every ω iff β ≥ h/2 (derived; the threshold is measured for both
placements). `AddFlexibleLink` refuses anything else with a `ValueError` that says how to fix it.
"""

from __future__ import annotations

import copy
import dataclasses as dc
import math
from collections.abc import Sequence

import numpy as np
from pydrake.geometry import AddContactMaterial, Cylinder, GeometryId, ProximityProperties, Rgba, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import (
    CoulombFriction,
    DiscreteContactApproximation,
    ExternallyAppliedSpatialForce,
    MultibodyPlant,
)
from pydrake.multibody.tree import (
    BallRpyJoint,
    FixedOffsetFrame,
    ForceElement,
    Frame,
    Joint,
    LinearBushingRollPitchYaw,
    ModelInstanceIndex,
    MultibodyForces,
    RevoluteJoint,
    RevoluteSpring,
    RigidBody,
    RotationalInertia,
    SpatialInertia,
    WeldJoint,
)
from pydrake.systems.framework import Context

from flexdrake.core import paper
from flexdrake.core.checks import is_finite_real
from flexdrake.core.params import FlexibleLinkParams

__all__ = [
    "DEFAULT_JOINT_PLACEMENT",
    "DEFAULT_NODE_JOINT",
    "DEFAULT_NUM_SEGMENTS",
    "FIRST_MODE_BETA_L",
    "JOINT_PLACEMENTS",
    "NODE_JOINTS",
    "AddFlexibleLink",
    "AddPaperLoadFixture",
    "FlexibleLinkModel",
    "PaperLoadFixture",
    "SolveLinkStaticEquilibrium",
    "gauss_alternating_degree",
    "joint_layout",
    "station_fit_matrix",
    "station_interpolation_matrix",
]

FIRST_MODE_BETA_L: float = 1.8751040687119611
"""β₁L of the first bending mode of a clamped-free Euler-Bernoulli beam (dimensionless)."""
JOINT_PLACEMENTS: tuple[str, ...] = ("gauss", "midpoint")
"""The joint layouts of `AddFlexibleLink` (see `joint_layout`)."""
DEFAULT_JOINT_PLACEMENT: str = "gauss"
"""`AddFlexibleLink`'s default joint placement."""
DEFAULT_NUM_SEGMENTS: int = 5
"""`AddFlexibleLink`'s default node count N: the smallest that meets every accuracy target of
`benchmarks/bench_link_accuracy.py` with Gauss–Legendre joints (docs/simulation.md, section 1)."""
NODE_JOINTS: tuple[str, ...] = ("ball", "revolute")
"""How `AddFlexibleLink` builds a node's three rotations: "ball", one `BallRpyJoint` with a
`LinearBushingRollPitchYaw` (gimbal springs); "revolute", three `RevoluteJoint`s with a `RevoluteSpring` each, the
first two on massless carrier bodies. The same kinematics and spring energy as functions of the three angles, so
the same statics; the ball costs the plant one body and one mobilizer per node instead of three."""
DEFAULT_NODE_JOINT: str = "ball"
"""`AddFlexibleLink`'s default node joint (docs/simulation.md sections 1 and 3: the held arm ~9 % faster)."""

_AXES = np.eye(3)
_CHANNEL_NAMES = ("twist", "bend_y", "bend_z")
# A BallRpyJoint's angles [roll, pitch, yaw] give R_FM = Rz(yaw) Ry(pitch) Rx(roll): the z-y-x node with
# [θx, θy, θz] = [roll, pitch, yaw]. Its frames turned by Q = Ry(90°) on both sides give Q R_FM Qᵀ =
# Rx(yaw) Ry(pitch) Rz(−roll): the x-y-z node with [θx, θy, θz] = [yaw, pitch, −roll]. Per node order: the ball's
# coordinate of each channel [x, y, z] and its sign.
_X_NODE_BALL_XYZ = RigidTransform(RotationMatrix.MakeYRotation(math.pi / 2.0))
_BALL_CHANNEL_COORDINATE = {
    (0, 1, 2): (np.array([2, 1, 0]), np.array([1.0, 1.0, -1.0])),
    (2, 1, 0): (np.array([0, 1, 2]), np.array([1.0, 1.0, 1.0])),
}
_TUBE_COLOR = Rgba(0.75, 0.77, 0.80, 1.0)
_GAUGE_COLOR = Rgba(0.95, 0.55, 0.10, 1.0)
_PROBE_COLOR = Rgba(0.20, 0.35, 0.80, 1.0)
_FIXTURE_COLOR = Rgba(0.35, 0.35, 0.38, 1.0)
_SAP_FAMILY = (
    DiscreteContactApproximation.kSap,
    DiscreteContactApproximation.kSimilar,
    DiscreteContactApproximation.kLagged,
)
_GAUGE_MARKER_LENGTH = 0.01  # axial length of the visual ring that marks a gauge station (m)


def station_interpolation_matrix(
    node_arc_lengths: np.ndarray, station_arc_lengths: np.ndarray, *, kind: str = "linear"
) -> np.ndarray:
    """Weights W, shape (N_e, N), of the interpolation from node values to stations: station values = W @ nodes.

    kind "linear": piecewise linear; stations between two nodes use those two, stations beyond the first or last
    node are extrapolated linearly from the two nearest nodes (exact for a linearly varying field, e.g. the moment
    of a tip load). kind "lagrange": the polynomial of degree N − 1 through all N nodes (exact for a field that is
    a polynomial of degree ≤ N − 1), `station_fit_matrix` with `alternating_degree=-1`; well conditioned on
    Gauss–Legendre nodes, not on many equispaced ones (Runge).
    """
    s_nodes = _check_nodes(node_arc_lengths)
    s_stations = np.asarray(station_arc_lengths, dtype=float)
    if kind == "lagrange":
        return station_fit_matrix(s_nodes, np.ones_like(s_nodes), s_stations, alternating_degree=-1)
    if kind != "linear":
        raise ValueError(f"station_interpolation_matrix: kind={kind!r} must be 'linear' or 'lagrange'")
    W = np.zeros((s_stations.size, s_nodes.size))
    intervals = np.clip(np.searchsorted(s_nodes, s_stations) - 1, 0, s_nodes.size - 2)
    for i, (s, a) in enumerate(zip(s_stations, intervals, strict=True)):
        w_b = (s - s_nodes[a]) / (s_nodes[a + 1] - s_nodes[a])
        W[i, a] = 1.0 - w_b
        W[i, a + 1] = w_b
    return W


def _check_nodes(node_arc_lengths: np.ndarray) -> np.ndarray:
    s_nodes = np.asarray(node_arc_lengths, dtype=float)
    if s_nodes.ndim != 1 or s_nodes.size < 2 or np.any(np.diff(s_nodes) <= 0):
        raise ValueError(f"node_arc_lengths={s_nodes!r} must hold at least two increasing arc lengths")
    return s_nodes


def station_fit_matrix(
    node_arc_lengths: np.ndarray,
    node_weights: np.ndarray,
    station_arc_lengths: np.ndarray,
    *,
    alternating_degree: int,
) -> np.ndarray:
    """Weights W, shape (N_e, N), of the read-out of node values at stations that ignores the joint-order artefact.

    The N node values κ_k are fitted exactly by p(s_k) + (−1)^k w_k q(s_k), with p a polynomial of degree
    d = N − 2 − m and q one of degree m = `alternating_degree` (N coefficients, N equations), and W returns p at
    the stations. So the read-out is exact for any field that is a polynomial of degree ≤ d, and blind to an
    alternating artefact (−1)^k w_k q(s_k). m = −1 is the Lagrange interpolation through the nodes (d = N − 1).

    Why (docs/simulation.md, section 1.4): with the joint order alternating from node to node (x-y-z, z-y-x), the
    joint angles over w_k differ from the rod's curvature by second-order terms (bend_y, the middle joint of a
    node: ±½ w_k κ_x κ_z (1 + GJ/EI)) whose sign alternates with k: under the paper's load at N = 5 that is
    ~5 µε in ε_y, which a plain Lagrange read-out passes on. The polynomials are evaluated in the Legendre basis on the
    node span mapped to [−1, 1] (well conditioned on Gauss–Legendre nodes).

    Raises:
        ValueError: for invalid nodes or weights, m < −1 or d < 0, or a singular fit.
    """
    s_nodes = _check_nodes(node_arc_lengths)
    w = np.asarray(node_weights, dtype=float)
    s_stations = np.asarray(station_arc_lengths, dtype=float)
    N = s_nodes.size
    m = int(alternating_degree)
    d = N - 2 - m
    if w.shape != s_nodes.shape or not np.all(np.isfinite(w) & (w > 0)):
        raise ValueError(f"station_fit_matrix: node_weights={node_weights!r} must be N positive numbers")
    if m < -1 or d < 0:
        raise ValueError(f"station_fit_matrix: alternating_degree={alternating_degree!r} must lie in [-1, N - 2]")
    centre, half = (s_nodes[0] + s_nodes[-1]) / 2.0, (s_nodes[-1] - s_nodes[0]) / 2.0
    x, t = (s_nodes - centre) / half, (s_stations - centre) / half
    P = np.polynomial.legendre.legvander(x, d)  # (N, d + 1)
    columns = [P]
    if m >= 0:
        alternating = (-1.0) ** np.arange(N) * w / w.mean()
        columns.append(alternating[:, None] * np.polynomial.legendre.legvander(x, m))
    A = np.hstack(columns)  # (N, N): node values = A @ coefficients
    B = np.hstack([np.polynomial.legendre.legvander(t, d), np.zeros((t.size, N - d - 1))])
    if np.linalg.cond(A) > 1e10:
        raise ValueError(f"station_fit_matrix: the fit of degrees ({d}, {m}) is singular on these nodes")
    return np.linalg.solve(A.T, B.T).T


def gauss_alternating_degree(num_segments: int) -> int:
    """m of `station_fit_matrix` for the Gauss read-out of N nodes: 1 for N ≥ 5 (d = N − 3 ≥ 2), 0 for N = 4
    (d = 2), −1 (Lagrange, d = N − 1) below: exact for the moments of tip loads and the self-weight (degree ≤ 2)
    for N ≥ 3, blind to the joint-order artefact (linear q) from N = 5 on."""
    return max(-1, min(1, int(num_segments) - 4))


def joint_layout(length: float, num_segments: int, joint_placement: str = "gauss") -> tuple[np.ndarray, np.ndarray]:
    """(node_arc_lengths, node_weights) of the lumped link's N joint nodes on [0, `length`], each shape (N,), in m.

    "gauss": the N-point Gauss–Legendre nodes and weights of [0, L] (Σ w_k = L). "midpoint": s_k = (k + ½) L/N,
    w_k = L/N. Node k's joints have the stiffnesses [GJ, EI_y, EI_z] / w_k, and κ_k = θ_k / w_k is the curvature
    they stand for.
    """
    if joint_placement not in JOINT_PLACEMENTS:
        raise ValueError(f"joint_placement={joint_placement!r} must be one of {JOINT_PLACEMENTS}")
    N = int(num_segments)
    if joint_placement == "midpoint":
        ds = length / N
        return (np.arange(N) + 0.5) * ds, np.full(N, ds)
    xi, omega = np.polynomial.legendre.leggauss(N)
    return (xi + 1.0) * length / 2.0, omega * length / 2.0


@dc.dataclass(frozen=True, eq=False)
class FlexibleLinkModel:
    """Handle to a flexible link added to a MultibodyPlant by `AddFlexibleLink`.

    Node k (k = 0 … N−1) at arc length `node_arc_lengths[k]`, with quadrature weight `node_weights[k]`, has three
    rotation angles, its channels c = 0, 1, 2 (twist about x, bending about y, bending about z, in that order
    whatever their order in the chain), of spring stiffness [GJ, EI_y, EI_z] / node_weights[k]. Channel (k, c) is
    the plant's position `channel_positions[k, c]` times `channel_signs[k, c]` (its rate, to first order in the
    angles, the velocity `channel_velocities[k, c]` times the same sign); `channel_angles` and
    `set_channel_angles` read and write them whatever `node_joint` is.
    `bodies[j]` is segment j (j = 0 … N: from the clamp to node 0, between nodes j − 1 and j, from node N − 1 to
    the tip); each segment's body frame sits at its proximal end with x along the undeformed axis. The readout
    methods that need state indices require a finalised plant.
    """

    link: FlexibleLinkParams
    """The physical link."""
    model_instance: ModelInstanceIndex
    """The model instance holding every body, joint and frame of the link."""
    base_frame: Frame
    """{C0}, at the clamp, x along the undeformed neutral axis (fixed in `base_body`)."""
    endpoint_frame: Frame
    """{Cn}, fixed in the tip segment at arc length L (the frame {C(L)} of docs/math.md)."""
    base_body: RigidBody
    """The root segment [0, node_arc_lengths[0]], welded to the parent."""
    base_weld: WeldJoint
    """The weld from the parent frame to {C0}; its child frame is {C0}, so the plant's reaction-forces port reports
    the wrench that the parent applies on the link at C0, expressed in {C0} (a wrist force/torque sensor), at entry
    `int(base_weld.index())`; with sampled output ports it holds the value of the last step."""
    bodies: tuple[RigidBody, ...]
    """The N + 1 rigid segments, root to tip."""
    joints: tuple[Joint, ...]
    """The node joints: "ball", the N `BallRpyJoint`s, node k's `joints[k]`; "revolute", the 3N `RevoluteJoint`s,
    channel-major per node: [twist_0, bend_y_0, bend_z_0, twist_1, …]."""
    springs: tuple[ForceElement, ...]
    """The joints' springs, in the order of `joints`: a `LinearBushingRollPitchYaw` per ball joint (gimbal torque
    stiffnesses on [roll, pitch, yaw]) or a `RevoluteSpring` per revolute joint."""
    node_joint: str
    """"ball" or "revolute" (`NODE_JOINTS`)."""
    channel_joints: np.ndarray
    """Shape (N, 3), int: the index in `joints` of the joint that carries channel c of node k."""
    channel_coordinates: np.ndarray
    """Shape (N, 3), int: which of that joint's coordinates it is (0 for a revolute joint; a ball's 0 roll, 1
    pitch, 2 yaw)."""
    channel_signs: np.ndarray
    """Shape (N, 3), ±1: channel angle = sign × the plant position (−1 for a ball's roll at an x-y-z node)."""
    num_segments: int
    """N, the number of joint nodes (N + 1 rigid segments)."""
    joint_placement: str
    """"gauss" or "midpoint" (`joint_layout`)."""
    node_arc_lengths: np.ndarray
    """s_k, shape (N,), in m: the N-point Gauss–Legendre nodes of [0, L] ("gauss") or (k + ½) L/N ("midpoint")."""
    node_weights: np.ndarray
    """w_k, shape (N,), in m, Σ w_k = L: the Gauss–Legendre weights ("gauss") or L/N ("midpoint"). Node k's
    joints have stiffness [GJ, EI_y, EI_z] / w_k, and its joint angles over w_k are the curvature at s_k."""
    damping_per_stiffness: float
    """β = d/k of every joint (s)."""
    damping_ratio: float
    """Damping ratio of the first bending mode of the clamped link (dimensionless)."""
    station_weights: np.ndarray
    """W, shape (N_e, N): station curvatures = W @ node curvatures (every channel alike). "gauss":
    `station_fit_matrix(node_arc_lengths, node_weights, link.station_arc_lengths,
    alternating_degree=gauss_alternating_degree(N))`; "midpoint": `station_interpolation_matrix(node_arc_lengths,
    link.station_arc_lengths)` (linear)."""
    probe_geometry: GeometryId | None = None
    """GeometryId of the probe-tip collision sphere, or None."""

    # --------------------------------------------------------------- derived data
    @property
    def num_stations(self) -> int:
        """N_e."""
        return self.link.num_stations

    @property
    def joint_stiffness(self) -> np.ndarray:
        """Spring stiffness of every channel, shape (3N,), node-major [twist_0, bend_y_0, bend_z_0, …], in
        N·m/rad (read from the springs)."""
        if self.node_joint == "revolute":
            return np.array([spring.default_stiffness() for spring in self.springs])
        return self._per_channel([spring.torque_stiffness_constants() for spring in self.springs])

    @property
    def joint_damping(self) -> np.ndarray:
        """Viscous damping of every channel, shape (3N,), in the order of `joint_stiffness`, in N·m·s/rad (read
        from the joints): β × stiffness for revolute nodes; a ball node's one coefficient, β × its bending
        stiffness, on all three."""
        return np.repeat([joint.default_damping() for joint in self.joints], 3 if self.node_joint == "ball" else 1)

    def set_joint_damping(self, damping: np.ndarray) -> None:
        """Sets every channel's viscous damping (N·m·s/rad, shape (3N,), the order of `joint_stiffness`) as the
        joints' default damping: call before the plant is finalised. `AddFlexibleLink`'s stability guard is not
        re-run (for tests of the guard itself)."""
        damping = np.asarray(damping, dtype=float).reshape(self.num_segments, 3)
        if self.node_joint == "revolute":
            for joint, d in zip(self.joints, damping.ravel(), strict=True):
                joint.set_default_damping(float(d))
            return
        for k, joint in enumerate(self.joints):
            if np.ptp(damping[k]) != 0.0:
                raise ValueError(
                    f"FlexibleLinkModel.set_joint_damping: damping[{3 * k}:{3 * k + 3}]={damping[k].tolist()!r} "
                    "must be equal: a ball node's joint has one damping coefficient for its three axes"
                )
            joint.set_default_damping_vector(np.full(3, damping[k, 0]))

    @property
    def channel_positions(self) -> np.ndarray:
        """Shape (N, 3), int: the plant position index of channel c of node k (finalised plant)."""
        starts = np.array([joint.position_start() for joint in self.joints])
        return starts[self.channel_joints] + self.channel_coordinates

    @property
    def channel_velocities(self) -> np.ndarray:
        """Shape (N, 3), int: the plant velocity index of channel c of node k (finalised plant)."""
        starts = np.array([joint.velocity_start() for joint in self.joints])
        return starts[self.channel_joints] + self.channel_coordinates

    def _per_channel(self, per_joint: list) -> np.ndarray:
        """Per-coordinate [roll, pitch, yaw] values of the ball joints → shape (3N,) in channel order."""
        values = np.array([np.asarray(v, dtype=float) for v in per_joint])
        return np.take_along_axis(values, self.channel_coordinates, axis=1).ravel()

    def channel_angles(self, plant_context: Context) -> np.ndarray:
        """The nodes' rotation angles [θx, θy, θz] per node, shape (N, 3), in rad."""
        plant = self.base_body.GetParentPlant()
        return self.channel_signs * plant.GetPositions(plant_context)[self.channel_positions]

    def set_channel_angles(self, plant_context: Context, angles: np.ndarray) -> None:
        """Sets the nodes' rotation angles (shape (N, 3), rad) in `plant_context`; other positions unchanged."""
        plant = self.base_body.GetParentPlant()
        q = plant.GetPositions(plant_context).copy()
        q[self.channel_positions] = self.channel_signs * np.asarray(angles, dtype=float).reshape(-1, 3)
        plant.SetPositions(plant_context, q)

    @property
    def first_bending_frequency(self) -> float:
        """Closed-form first bending frequency of the clamped link alone, (β₁L)²/(2π)·√(EI/(μL⁴)), in Hz."""
        return _first_bending_omega(self.link) / (2.0 * math.pi)

    # ------------------------------------------------------------------ read-out
    def curvature_readout(self, plant: MultibodyPlant) -> np.ndarray:
        """Constant matrix K_κ, shape (3·N_e, plant.num_multibody_states()), such that κ = K_κ [q; v].

        Row 3i + c is channel c ∈ {x (twist), y, z} of station i, in rad/m. Requires a finalised plant.
        """
        if not plant.is_finalized():
            raise RuntimeError("FlexibleLinkModel.curvature_readout: finalise the plant first")
        K = np.zeros((3 * self.num_stations, plant.num_multibody_states()))
        columns = self.channel_positions
        for k in range(self.num_segments):
            for c in range(3):
                K[c::3, columns[k, c]] += self.channel_signs[k, c] * self.station_weights[:, k] / self.node_weights[k]
        return K

    def strain_readout(self, plant: MultibodyPlant) -> np.ndarray:
        """Constant matrix K_ε = diag(c) K_κ, shape (3·N_e, plant.num_multibody_states()): ε = K_ε [q; v]."""
        return np.tile(self.link.active_radii, self.num_stations)[:, None] * self.curvature_readout(plant)

    def node_curvatures(self, plant_context: Context) -> np.ndarray:
        """κ at the nodes from the joint angles, κ_k = θ_k / w_k, shape (N, 3), columns [κx, κy, κz], in rad/m."""
        return self.channel_angles(plant_context) / self.node_weights[:, None]

    def station_curvatures(self, plant_context: Context) -> np.ndarray:
        """κ at the gauge stations (node values interpolated with `station_weights`), shape (N_e, 3), in rad/m."""
        return self.station_weights @ self.node_curvatures(plant_context)

    def station_strains(self, plant_context: Context) -> np.ndarray:
        """Ideal gauge strains [ε_α, ε_y, ε_z] per station, concatenated, shape (3·N_e,), dimensionless."""
        return (self.station_curvatures(plant_context) * self.link.active_radii).ravel()

    def calc_X_C0Cn(self, plant_context: Context) -> RigidTransform:
        """The plant's true endpoint pose X_C0Cn (the ground truth for the estimators)."""
        return self.endpoint_frame.CalcPose(plant_context, self.base_frame)


def _first_bending_omega(link: FlexibleLinkParams) -> float:
    """ω₁ of the clamped-free link in rad/s."""
    return FIRST_MODE_BETA_L**2 * math.sqrt(link.bending_stiffness / (link.mass_per_length * link.length**4))


def _tube_inertia(link: FlexibleLinkParams, length: float) -> SpatialInertia:
    """Spatial inertia of a tube segment of `length` (m) about its proximal end, axis along x."""
    mass = link.mass_per_length * length
    r2 = (link.outer_diameter**2 + link.inner_diameter**2) / 4.0  # R_o² + R_i²
    I_axial = mass * r2 / 2.0
    I_transverse = mass * (3.0 * r2 + length**2) / 12.0
    return SpatialInertia.MakeFromCentralInertia(
        mass, [length / 2.0, 0.0, 0.0], RotationalInertia(I_axial, I_transverse, I_transverse)
    )


DEFAULT_DAMPING_RATIO = 0.03
"""ζ₁ of the simulated link when none is given and it is stable: a few per cent, as a clamped metal tube with its
fixture shows."""
_DAMPING_MARGIN = 1.25  # above the stability limit, when the default must be raised


def minimum_stable_damping_ratio(link: FlexibleLinkParams, time_step: float) -> float:
    """The smallest first-mode damping ratio ζ₁ at which the lumped link is stable on a SAP plant of `time_step`
    (s): every joint needs damping ≥ stiffness × time_step / 2, and with stiffness-proportional damping that is
    ζ₁ ≥ ω₁ time_step / 4, whatever the segment count (docs/simulation.md, section 2)."""
    return _first_bending_omega(link) * float(time_step) / 4.0


def default_damping_ratio(link: FlexibleLinkParams, time_step: float) -> float:
    """`DEFAULT_DAMPING_RATIO`, or 1.25 × `minimum_stable_damping_ratio` where the default would be unstable
    (a shorter or stiffer link than the paper's, a longer time step)."""
    if time_step <= 0.0:
        return DEFAULT_DAMPING_RATIO  # a continuous plant: refused by the stability check, with its own message
    return max(DEFAULT_DAMPING_RATIO, _DAMPING_MARGIN * minimum_stable_damping_ratio(link, time_step))


def _check_stability(
    plant: MultibodyPlant, damping: np.ndarray, stiffness: np.ndarray, damping_ratio: float, omega_1: float
) -> None:
    """Raises ValueError unless the plant and joint damping satisfy docs/simulation.md's stability rules."""
    h = plant.time_step()
    if h <= 0.0:
        raise ValueError(
            "AddFlexibleLink: the plant is continuous (time_step=0); the flexible link needs a discrete plant "
            "with a SAP-family solver: use MultibodyPlantConfig(time_step=1e-3, "
            "discrete_contact_approximation='lagged' or 'sap')"
        )
    approximation = plant.get_discrete_contact_approximation()
    if approximation not in _SAP_FAMILY:
        raise ValueError(
            f"AddFlexibleLink: discrete_contact_approximation={approximation!r} is unstable with the link's joint "
            "springs (TAMSI treats joint damping explicitly and blows up within 50 ms); set "
            "discrete_contact_approximation to 'lagged' or 'sap' (plant.set_discrete_contact_approximation)"
        )
    # Explicit spring, implicit damper: every joint needs d >= k h / 2. With d = βk for all joints (unequal k for
    # Gauss placement) the ratio is the same for every joint, 2β/h, and the rule is the modal stability condition
    # β >= h/2 of M q̈ + βK q̇ + K q = 0 (module docstring).
    ratio = damping / (stiffness * h / 2.0)
    worst = int(np.argmin(ratio))
    if ratio[worst] < 1.0:
        zeta_min = damping_ratio / ratio[worst]
        h_max = h * ratio[worst]
        raise ValueError(
            f"AddFlexibleLink: damping_ratio={damping_ratio!r} with time_step={h!r} is unstable: joint "
            f"{worst} ({_CHANNEL_NAMES[worst % 3]} at node {worst // 3}) has damping {damping[worst]:.4g} "
            f"N·m·s/rad < stiffness × time_step / 2 = {stiffness[worst] * h / 2.0:.4g}; raise damping_ratio to "
            f"at least {zeta_min:.4g} (first mode {omega_1 / (2 * math.pi):.3g} Hz) or shorten the time step "
            f"to at most {h_max:.3g} s"
        )


def _register_visual(
    plant: MultibodyPlant, body: RigidBody, X_BG: RigidTransform, shape: object, name: str, color: Rgba
) -> None:
    if plant.geometry_source_is_registered():
        plant.RegisterVisualGeometry(body, X_BG, shape, name, color.rgba)


_X_CYLINDER_ALONG_X = RotationMatrix.MakeYRotation(math.pi / 2.0)  # Cylinder's axis is its z; turn it to x


def _frozen(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


@dc.dataclass(frozen=True)
class _NodeSite:
    """Where node k goes: its `plant` and model `instance`, the rotations' `order` (axes, parent to child), the
    node's `frame` on the inboard segment, the outboard segment `child`, the channels' `stiffness` [GJ, EI, EI] / w_k
    (N·m/rad) and β (s)."""

    plant: MultibodyPlant
    instance: ModelInstanceIndex
    k: int
    order: tuple[int, int, int]
    frame: Frame
    child: RigidBody
    stiffness: np.ndarray
    beta: float


_NodeJoints = tuple[list[Joint], list[ForceElement], np.ndarray, np.ndarray, np.ndarray]
"""A node's joints and springs, and per channel [x, y, z]: the joint's index among them, its coordinate, the sign."""


def _add_revolute_node(site: _NodeSite) -> _NodeJoints:
    """Node k as three `RevoluteJoint`s about the axes in `order`, from `frame` to `child`, each with a
    `RevoluteSpring` of its channel's `stiffness` and damping β × stiffness. Two massless bodies carry the first
    two joints; the mass matrix stays regular because `child` has inertia about all three axes."""
    plant, k, frame, stiffness, beta = site.plant, site.k, site.frame, site.stiffness, site.beta
    carriers = [plant.AddRigidBody(f"node_{k}_carrier_{i}", site.instance, SpatialInertia.Zero()) for i in (0, 1)]
    child_frames = [carriers[0].body_frame(), carriers[1].body_frame(), site.child.body_frame()]
    joints: list[Joint] = [None] * 3
    springs: list[ForceElement] = [None] * 3
    for c, child_frame in zip(site.order, child_frames, strict=True):
        joint = plant.AddJoint(
            RevoluteJoint(f"node_{k}_{_CHANNEL_NAMES[c]}", frame, child_frame, _AXES[c], damping=beta * stiffness[c])
        )
        joints[c] = joint
        springs[c] = plant.AddForceElement(RevoluteSpring(joint, 0.0, stiffness[c]))
        frame = child_frame
    return joints, springs, np.arange(3), np.zeros(3, dtype=int), np.ones(3)


def _add_ball_node(site: _NodeSite) -> _NodeJoints:
    """Node k as one `BallRpyJoint` from `frame` to `child` whose angles compose the three rotations in `order`
    (its frames turned by `_X_NODE_BALL_XYZ` for x-y-z), with a `LinearBushingRollPitchYaw` on the same frames:
    its gimbal torques −k θ on [roll, pitch, yaw] are the three revolute springs' (the same potential energy of
    the same angles). The joint's one damping coefficient, β × the node's bending stiffness, acts on its angular
    velocity (the three angles' rates to first order)."""
    plant, k, order, frame, child = site.plant, site.k, site.order, site.frame, site.child
    coordinates, signs = _BALL_CHANNEL_COORDINATE[order]
    X_FJ = RigidTransform() if order == (2, 1, 0) else _X_NODE_BALL_XYZ
    # Both frames fixed directly in their bodies (a frame offset from another offset frame costs the bushing a
    # chain of pose products at every evaluation: measured 4 % of the held arm's step), and the child's body frame
    # itself where no turn is needed.
    X_PF = frame.GetFixedPoseInBodyFrame() @ X_FJ
    frame_on_parent = plant.AddFrame(FixedOffsetFrame(f"node_{k}_ball_parent", frame.body().body_frame(), X_PF))
    frame_on_child = child.body_frame()
    if order != (2, 1, 0):
        frame_on_child = plant.AddFrame(FixedOffsetFrame(f"node_{k}_ball_child", child.body_frame(), X_FJ))
    per_coordinate = np.empty(3)
    per_coordinate[coordinates] = site.stiffness
    # One damping coefficient for the three axes (measured: Drake's BallRpyJoint damps as if its damping vector
    # were uniform; a per-axis vector gave the first mode ζ = 2.66 % where 3 % was asked): β × the largest
    # stiffness, the bending's (EI ≥ GJ). The twist is then damped more than β GJ, which keeps every channel's
    # d ≥ k h / 2 and changes nothing measurable: the twist's first mode (~560 Hz) is overdamped either way.
    damping = site.beta * float(site.stiffness.max())
    joint = plant.AddJoint(BallRpyJoint(f"node_{k}", frame_on_parent, frame_on_child, damping))
    zero = np.zeros(3)
    spring = plant.AddForceElement(
        LinearBushingRollPitchYaw(frame_on_parent, frame_on_child, per_coordinate, zero, zero, zero)
    )
    return [joint], [spring], np.zeros(3, dtype=int), coordinates, signs


def AddFlexibleLink(
    plant: MultibodyPlant,
    link: FlexibleLinkParams,
    *,
    flange_frame: Frame | None = None,
    X_FC0: RigidTransform | None = None,
    num_segments: int = DEFAULT_NUM_SEGMENTS,
    joint_placement: str = DEFAULT_JOINT_PLACEMENT,
    node_joint: str = DEFAULT_NODE_JOINT,
    damping_ratio: float | None = None,
    name: str = "flexible_link",
    probe_radius: float | None = None,
    probe_contact: ProximityProperties | None = None,
    gauge_markers: bool = True,
) -> FlexibleLinkModel:
    """Adds the lumped flexible link to an unfinalised discrete plant and welds {C0} to `flange_frame`.

    Args:
        plant: discrete MultibodyPlant with a SAP-family contact approximation ("lagged" or "sap"), not finalised.
        link: geometry, material and gauge stations.
        flange_frame: the frame F the clamp is welded to (an arm's flange); the world frame if None.
        X_FC0: pose of {C0} in F; identity if None.
        num_segments: N ≥ 2, the number of joint nodes (3N degrees of freedom, N + 1 rigid segments).
        joint_placement: "gauss" (the N-point Gauss–Legendre nodes of [0, L], joint stiffnesses EI/w_k and GJ/w_k,
            Lagrange read-out) or "midpoint" (equal segments, EI/ds and GJ/ds, linear read-out); see the module
            docstring and `joint_layout`.
        node_joint: "ball" (one `BallRpyJoint` and gimbal springs per node) or "revolute" (three `RevoluteJoint`s
            and `RevoluteSpring`s); the same statics, the ball faster (`NODE_JOINTS`).
        damping_ratio: damping ratio ζ₁ of the first bending mode of the clamped link alone; every joint gets
            damping β·stiffness with β = 2ζ₁/ω₁. Must satisfy β ≥ time_step/2, i.e. ζ₁ ≥ ω₁·time_step/4
            (`minimum_stable_damping_ratio`: 0.0194 at 1 ms for the paper's link). None: `default_damping_ratio`
            (3 %, or 1.25 × the minimum where 3 % would be unstable).
        name: name of the new model instance.
        probe_radius: radius (m) of a collision (and visual) sphere centred at the endpoint Cno; None for none.
        probe_contact: proximity properties of the probe sphere; None means Coulomb friction μ = 0.5 and the
            plant's default point-contact stiffness and dissipation.
        gauge_markers: add a visual ring at every gauge station.

    Raises:
        ValueError: for an unstable solver/time step/damping combination (the message says how to fix it) or an
            invalid argument.
    """
    if plant.is_finalized():
        raise ValueError("AddFlexibleLink: the plant is already finalised; add the link before plant.Finalize()")
    if isinstance(num_segments, bool) or not isinstance(num_segments, (int, np.integer)) or num_segments < 2:
        raise ValueError(f"AddFlexibleLink: num_segments={num_segments!r} must be an integer >= 2")
    if joint_placement not in JOINT_PLACEMENTS:
        raise ValueError(f"AddFlexibleLink: joint_placement={joint_placement!r} must be one of {JOINT_PLACEMENTS}")
    if node_joint not in NODE_JOINTS:
        raise ValueError(f"AddFlexibleLink: node_joint={node_joint!r} must be one of {NODE_JOINTS}")
    if damping_ratio is None:
        damping_ratio = default_damping_ratio(link, plant.time_step())
    if not (is_finite_real(damping_ratio) and damping_ratio > 0.0):
        raise ValueError(f"AddFlexibleLink: damping_ratio={damping_ratio!r} must be a finite positive number")
    if probe_radius is not None and not (is_finite_real(probe_radius) and probe_radius > 0.0):
        raise ValueError(f"AddFlexibleLink: probe_radius={probe_radius!r} must be None or positive (m)")
    link = copy.deepcopy(link)  # the model keeps its own copy of the parameters it was built from
    link.validate()
    N = int(num_segments)
    L = link.length
    node_arc_lengths, node_weights = joint_layout(L, N, joint_placement)
    omega_1 = _first_bending_omega(link)
    beta = 2.0 * damping_ratio / omega_1
    node_stiffness = link.section_stiffness[None, :] / node_weights[:, None]  # [GJ, EI_y, EI_z] / w_k, N·m/rad
    stiffness = node_stiffness.ravel()
    _check_stability(plant, beta * stiffness, stiffness, damping_ratio, omega_1)

    instance = plant.AddModelInstance(name)
    # Segment j spans [starts[j], starts[j] + lengths[j]]: clamp → node 0, node j−1 → node j, node N−1 → tip. Each
    # has the true distributed mass of its length.
    starts = np.concatenate([[0.0], node_arc_lengths])
    lengths = np.diff(np.concatenate([starts, [L]]))
    bodies: list[RigidBody] = []
    for j, length in enumerate(lengths):
        body = plant.AddRigidBody(f"segment_{j}", instance, _tube_inertia(link, length))
        X_BG = RigidTransform(_X_CYLINDER_ALONG_X, [length / 2.0, 0.0, 0.0])
        _register_visual(plant, body, X_BG, Cylinder(link.outer_diameter / 2.0, length), f"tube_{j}", _TUBE_COLOR)
        bodies.append(body)
    base_body = bodies[0]
    base_frame = plant.AddFrame(FixedOffsetFrame("C0", base_body.body_frame(), RigidTransform()))
    parent = plant.world_frame() if flange_frame is None else flange_frame
    base_weld = plant.WeldFrames(parent, base_frame, RigidTransform() if X_FC0 is None else X_FC0)

    add_node = _add_ball_node if node_joint == "ball" else _add_revolute_node
    nodes = []
    for k in range(N):
        frame = plant.AddFrame(
            FixedOffsetFrame(f"node_{k}", bodies[k].body_frame(), RigidTransform([lengths[k], 0.0, 0.0]))
        )
        # The order of the three rotations alternates from node to node (x-y-z, then z-y-x): a fixed order adds a
        # spurious rotation ½ θ_i θ_j (e_i × e_j) per node, which accumulates to a 1/N error in the twist-bending
        # coupling; alternating cancels it pairwise.
        order = (0, 1, 2) if k % 2 == 0 else (2, 1, 0)
        nodes.append(add_node(_NodeSite(plant, instance, k, order, frame, bodies[k + 1], node_stiffness[k], beta)))
    joints = tuple(joint for node in nodes for joint in node[0])
    springs = tuple(spring for node in nodes for spring in node[1])
    tip = bodies[-1]
    endpoint_frame = plant.AddFrame(FixedOffsetFrame("Cn", tip.body_frame(), RigidTransform([lengths[-1], 0, 0])))

    if gauge_markers:
        ring = Cylinder(1.15 * link.outer_diameter / 2.0, _GAUGE_MARKER_LENGTH)
        segment_of = np.clip(np.searchsorted(starts, link.station_arc_lengths, side="right") - 1, 0, N)
        for i, (s, j) in enumerate(zip(link.station_arc_lengths, segment_of, strict=True)):
            X_BG = RigidTransform(_X_CYLINDER_ALONG_X, [s - starts[j], 0.0, 0.0])
            _register_visual(plant, bodies[j], X_BG, ring, f"gauge_{i}", _GAUGE_COLOR)

    probe_geometry = None
    if probe_radius is not None and plant.geometry_source_is_registered():
        properties = probe_contact
        if properties is None:
            properties = ProximityProperties()
            AddContactMaterial(friction=CoulombFriction(0.5, 0.5), properties=properties)
        X_BP = RigidTransform([lengths[-1], 0.0, 0.0])
        probe_geometry = plant.RegisterCollisionGeometry(tip, X_BP, Sphere(probe_radius), "probe", properties)
        _register_visual(plant, tip, X_BP, Sphere(probe_radius), "probe", _PROBE_COLOR)

    if joint_placement == "gauss":
        station_weights = station_fit_matrix(
            node_arc_lengths, node_weights, link.station_arc_lengths, alternating_degree=gauss_alternating_degree(N)
        )
    else:
        station_weights = station_interpolation_matrix(node_arc_lengths, link.station_arc_lengths)
    return FlexibleLinkModel(
        link=link,
        model_instance=instance,
        base_frame=base_frame,
        endpoint_frame=endpoint_frame,
        base_body=base_body,
        base_weld=base_weld,
        bodies=tuple(bodies),
        joints=joints,
        springs=springs,
        node_joint=node_joint,
        channel_joints=_frozen(np.array([len(node[0]) * k + node[2] for k, node in enumerate(nodes)])),
        channel_coordinates=_frozen(np.array([node[3] for node in nodes])),
        channel_signs=_frozen(np.array([node[4] for node in nodes], dtype=float)),
        num_segments=N,
        joint_placement=joint_placement,
        node_arc_lengths=_frozen(node_arc_lengths),
        node_weights=_frozen(node_weights),
        damping_per_stiffness=beta,
        damping_ratio=damping_ratio,
        station_weights=_frozen(station_weights),
        probe_geometry=probe_geometry,
    )


def SolveLinkStaticEquilibrium(
    plant: MultibodyPlant,
    plant_context: Context,
    link_model: FlexibleLinkModel,
    *,
    external_forces: Sequence[ExternallyAppliedSpatialForce] = (),
    tolerance: float = 1e-13,
    max_iterations: int = 200,
) -> int:
    """Sets the link's joint angles in `plant_context` to its static equilibrium and its joint rates to zero.

    The equilibrium balances the plant's force elements (joint springs, gravity) and `external_forces` (dead loads,
    fixed in the world) on the link and everything outboard of it, with every other degree of freedom held at its
    value in `plant_context` (their velocities should be zero). It is the exact equilibrium of the lumped plant,
    including large rotations: a fixed-point iteration q ← q − K⁻¹ τ_ID(q), with τ_ID the inverse-dynamics
    residual at zero acceleration and K the joint stiffness; it converges while the loads' geometric stiffness
    is small against the link's (for loads well below buckling). Returns the number of iterations.

    Raises:
        RuntimeError: if the iteration does not converge to `tolerance` (rad) in `max_iterations`.
    """
    # Per channel: its position, its velocity (a ball's angular velocity component, the angle's rate to first
    # order: the iteration's fixed point is the equilibrium either way) and its stiffness.
    positions = link_model.channel_positions.ravel()
    velocities = link_model.channel_velocities.ravel()
    stiffness = link_model.joint_stiffness
    v = plant.GetVelocities(plant_context)
    v[velocities] = 0.0
    plant.SetVelocities(plant_context, v)
    zero_vdot = np.zeros(plant.num_velocities())
    forces = MultibodyForces(plant)
    world = plant.world_frame()
    for iteration in range(1, max_iterations + 1):
        forces.SetZero()
        plant.CalcForceElementsContribution(plant_context, forces)
        for F in external_forces:
            body = plant.get_body(F.body_index)
            p_BoBq_W = body.body_frame().CalcRotationMatrixInWorld(plant_context) @ F.p_BoBq_B
            body.AddInForce(plant_context, p_BoBq_W, F.F_Bq_W, world, forces)
        residual = plant.CalcInverseDynamics(plant_context, zero_vdot, forces)[velocities]
        step = residual / stiffness
        q = plant.GetPositions(plant_context)
        q[positions] -= step
        plant.SetPositions(plant_context, q)
        if np.max(np.abs(step)) <= tolerance:
            return iteration
    raise RuntimeError(
        f"SolveLinkStaticEquilibrium: no convergence in max_iterations={max_iterations!r} (last step "
        f"{np.max(np.abs(step)):.3g} rad > tolerance={tolerance!r}); the load may be near buckling"
    )


# ------------------------------------------------------------------------------------------ paper fixture
@dc.dataclass(frozen=True, eq=False)
class PaperLoadFixture:
    """Handle to the paper's extension bar and weight, added by `AddPaperLoadFixture`."""

    model_instance: ModelInstanceIndex
    bar_body: RigidBody
    """The massless extension bar, welded to {Cn}."""
    weight_body: RigidBody
    """The weight, welded to the bar with its centre of mass at the hanging point B."""
    mass: float
    """The hanging mass (kg)."""
    p_CnoB_Cn: np.ndarray
    """Hanging point B relative to the endpoint, in {Cn}, shape (3,), in m."""


_WEIGHT_RADIUS = 0.03  # radius of the solid sphere standing in for the weight's rotational inertia (m)
_BAR_RADIUS = 0.006  # visual radius of the extension bar (m)


def AddPaperLoadFixture(
    plant: MultibodyPlant,
    link_model: FlexibleLinkModel,
    mass: float,
    *,
    name: str = "paper_load",
    p_CnoB_Cn: np.ndarray | None = None,
) -> PaperLoadFixture:
    """Adds the paper's test fixture (Fig. 4) to the link's endpoint: an extension bar and a hanging weight.

    Simplifications (documented): the bar is massless (the paper's bar is light; the rod solver it is compared
    with has no bar mass either); the weight is welded to the bar with its centre of mass at the hanging point
    B = `p_CnoB_Cn` (default `flexdrake.core.paper.p_CnoB_Cn`), a solid sphere of radius 3 cm. Statically a welded point
    mass at B applies exactly the hanging weight's load (its weight through B, whatever the tip rotation);
    dynamically it does not swing like a pendulum.

    Args:
        plant: the unfinalised plant holding `link_model`.
        link_model: the link whose endpoint carries the fixture.
        mass: the hanging mass (kg), e.g. `flexdrake.core.paper.PAPER_MASSES[0]`.
        name: name of the new model instance.
        p_CnoB_Cn: hanging point in {Cn} (m), shape (3,); the paper's by default.
    """
    if not (math.isfinite(mass) and mass > 0.0):
        raise ValueError(f"AddPaperLoadFixture: mass={mass!r} must be a finite positive number (kg)")
    p = np.array(paper.p_CnoB_Cn if p_CnoB_Cn is None else p_CnoB_Cn, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"AddPaperLoadFixture: p_CnoB_Cn={p_CnoB_Cn!r} must be a finite 3-vector (m)")
    instance = plant.AddModelInstance(name)
    bar = plant.AddRigidBody("bar", instance, SpatialInertia.Zero())
    plant.WeldFrames(link_model.endpoint_frame, bar.body_frame(), RigidTransform())
    weight = plant.AddRigidBody("weight", instance, SpatialInertia.SolidSphereWithMass(mass, _WEIGHT_RADIUS))
    plant.WeldFrames(bar.body_frame(), weight.body_frame(), RigidTransform(p))
    length = float(np.linalg.norm(p))
    if length > 0.0:
        X_BarG = RigidTransform(RotationMatrix.MakeFromOneVector(p, 2), p / 2.0)
        _register_visual(plant, bar, X_BarG, Cylinder(_BAR_RADIUS, length), "bar", _FIXTURE_COLOR)
    _register_visual(plant, weight, RigidTransform(), Sphere(_WEIGHT_RADIUS), "weight", _FIXTURE_COLOR)
    return PaperLoadFixture(model_instance=instance, bar_body=bar, weight_body=weight, mass=float(mass), p_CnoB_Cn=p)
