"""Simulation truth: the true pose of a plant frame and the true contact force on a geometry.

Truth systems read the simulation plant (body poses, contact results); they exist to evaluate estimators and are
never wired into an estimator or a controller by the library. `ProbeContactTruth` computes the same contact force
after a run, from logged C++ ports (the plant's positions and the link's generalized contact forces), for runs that
log it often: reading the contact results in Python at every log instant cost the main job ~8 % of its time.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue, Value
from pydrake.geometry import GeometryId
from pydrake.math import RigidTransform
from pydrake.multibody.plant import ContactResults, MultibodyPlant
from pydrake.multibody.tree import Frame, JacobianWrtVariable, ModelInstanceIndex, RigidBody
from pydrake.systems.framework import Context, LeafSystem, ValueProducer

from flexdrake.core.serial_chain import SerialChain, frame_pose_vector

__all__ = ["ContactForceSensor", "FramePoseTruth", "ProbeContactTruth"]


class FramePoseTruth(LeafSystem):
    """The true world pose of a frame of the simulation plant (for evaluation only).

    .. pydrake_system::

        name: FramePoseTruth
        input_ports:
        - body_poses
        - plant_state (with chain)
        output_ports:
        - X_WF
        - X_WF_vector
        - X_WF_sampled_vector (with sample_period)

    `X_WF_vector` is the same pose as [p_WF (3, m); R_WF row-major (9)], what the runs' loggers read: computed from
    the body pose with numpy (one Python call per evaluation, no RigidTransform made), or, given the world-to-frame
    `chain` (`flexdrake.systems.serial_chain.pose_chain_from_plant`), from the plant's state [q; v] by the
    compiled pose pass (`core.serial_chain.frame_pose_vector`: no list of every body's pose converted to Python,
    the cost of the first; the same pose to round-off).

    With `sample_period` (and `chain`), `X_WF_sampled_vector` is that pose sampled at the instants k·sample_period
    and at initialisation, by a periodic discrete update, and held in state (served by C++): at t_k it reads the
    plant state of t_k before the plant's step, as a sensor updating at those instants does, so a logger sees
    beside an estimate the truth of the same instant (docs/simulation.md, "Update order at one instant"). NaN
    until the first sample (a context that was never initialised).

    `pose_vectors(positions)` computes the same pose for rows of the plant's positions, outside a simulation: a run
    that logs the plant's state (a C++ port) gets its truth after the run without a Python evaluation per log
    instant.
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        frame: Frame,
        chain: SerialChain | None = None,
        *,
        sample_period: float | None = None,
    ) -> None:
        super().__init__()
        if sample_period is not None and (chain is None or not sample_period > 0):
            raise ValueError(
                f"FramePoseTruth: sample_period={sample_period!r}; expected a period > 0 (s), with a chain"
            )
        self._plant, self._frame, self._chain_arrays = plant, frame, None
        self._body_index = int(frame.body().index())
        self._X_BF = frame.GetFixedPoseInBodyFrame()
        self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        if chain is not None:
            nq, arrays = plant.num_positions(), getattr(chain, "pose_arrays", ())
            if (
                not isinstance(chain, SerialChain)
                or chain.num_positions != nq
                or not self._reaches(plant, frame, arrays)
            ):
                got = getattr(chain, "num_positions", type(chain).__name__)
                raise ValueError(
                    f"FramePoseTruth: chain of {got} positions; expected the SerialChain of plant's path to the "
                    f"frame ({nq} positions)"
                )
            self._chain_arrays = arrays
            state = self.DeclareVectorInputPort("plant_state", plant.num_multibody_states())

            def calc_compiled(context: Context, out) -> None:
                pose = out.get_mutable_value()
                frame_pose_vector(state.Eval(context)[:nq], *arrays, pose)

            self.DeclareVectorOutputPort("X_WF_vector", 12, calc_compiled, prerequisites_of_calc={state.ticket()})
            if sample_period is not None:
                sampled = self.DeclareDiscreteState(np.full(12, np.nan))

                def sample(context: Context, discrete_state) -> None:
                    frame_pose_vector(state.Eval(context)[:nq], *arrays, discrete_state.get_mutable_value(sampled))

                self.DeclarePeriodicDiscreteUpdateEvent(sample_period, 0.0, sample)
                self.DeclareInitializationDiscreteUpdateEvent(sample)
                self.DeclareStateOutputPort("X_WF_sampled_vector", sampled)
        self.DeclareAbstractOutputPort(
            "X_WF",
            lambda: Value(RigidTransform()),
            lambda c, out: out.set_value(self._poses.Eval(c)[self._body_index] @ self._X_BF),
            prerequisites_of_calc={self._poses.ticket()},
        )
        X_BF = self._X_BF.GetAsMatrix34()
        R_BF, p_BF = X_BF[:, :3].copy(), X_BF[:, 3].copy()

        def calc_vector(context: Context, out) -> None:
            X_WB = self._poses.Eval(context)[self._body_index].GetAsMatrix34()
            R_WB = X_WB[:, :3]
            out.SetFromVector(np.concatenate([X_WB[:, 3] + R_WB @ p_BF, (R_WB @ R_BF).ravel()]))

        if chain is None:
            self.DeclareVectorOutputPort("X_WF_vector", 12, calc_vector, prerequisites_of_calc={self._poses.ticket()})

    def pose_vectors(self, positions: np.ndarray) -> np.ndarray:
        """The frame's world pose for each row of `positions` (k, nq) (the plant's generalized positions, e.g. the
        first nq columns of a logged `plant_state`), as `X_WF_vector`'s [p_WF (3, m); R_WF row-major (9)] rows,
        shape (k, 12): by the chain's compiled pose pass when the system has one (the same numbers as the ports),
        else by Drake's `CalcPoseInWorld` (the ports' pose to round-off)."""
        positions = np.asarray(positions, dtype=float)
        nq = self._plant.num_positions()
        if positions.ndim != 2 or positions.shape[1] != nq:
            raise ValueError(f"FramePoseTruth.pose_vectors: positions of shape {positions.shape}; expected (k, {nq})")
        out = np.empty((positions.shape[0], 12))
        if self._chain_arrays is not None:
            for q, pose in zip(positions, out, strict=True):
                frame_pose_vector(np.ascontiguousarray(q), *self._chain_arrays, pose)
            return out
        context = self._plant.CreateDefaultContext()
        for q, pose in zip(positions, out, strict=True):
            self._plant.SetPositions(context, q)
            X = self._frame.CalcPoseInWorld(context)
            pose[:3], pose[3:] = X.translation(), X.rotation().matrix().ravel()
        return out

    @staticmethod
    def _reaches(plant: MultibodyPlant, frame: Frame, arrays: tuple) -> bool:
        """Whether the chain's pose pass gives `frame`'s pose at the plant's default positions."""
        context = plant.CreateDefaultContext()
        pose = np.empty(12)
        frame_pose_vector(plant.GetPositions(context), *arrays, pose)
        X = frame.CalcPoseInWorld(context)
        return bool(np.allclose(pose, np.concatenate([X.translation(), X.rotation().matrix().ravel()]), atol=1e-12))


class ContactForceSensor(LeafSystem):
    """Total contact force on one geometry (e.g. the probe tip), in world components (for evaluation only).

    .. pydrake_system::

        name: ContactForceSensor
        input_ports:
        - contact_results
        output_ports:
        - f_W
        - in_contact

    `f_W` (3, N) is the force that the other bodies apply on the geometry's body through contacts of that geometry
    (point contact); `in_contact` is 1 while any such contact exists. A hydroelastic contact of the geometry is an
    error (RuntimeError when evaluated), not a silent zero: this truth signal sums point contacts only.
    """

    def __init__(self, plant: MultibodyPlant, geometry: GeometryId) -> None:
        super().__init__()
        self._geometry = geometry
        self._results = self.DeclareAbstractInputPort("contact_results", AbstractValue.Make(ContactResults()))
        cache = self.DeclareCacheEntry(
            "force",
            ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros(4)), calc=self._calc),
            prerequisites_of_calc={self._results.ticket()},
        )
        self.DeclareVectorOutputPort(
            "f_W", 3, lambda c, out: out.SetFromVector(cache.Eval(c)[:3]), prerequisites_of_calc={cache.ticket()}
        )
        self.DeclareVectorOutputPort(
            "in_contact",
            1,
            lambda c, out: out.SetAtIndex(0, cache.Eval(c)[3]),
            prerequisites_of_calc={cache.ticket()},
        )

    def _calc(self, context: Context, value: AbstractValue) -> None:
        results: ContactResults = self._results.Eval(context)
        for k in range(results.num_hydroelastic_contacts()):
            surface = results.hydroelastic_contact_info(k).contact_surface()
            if self._geometry in (surface.id_M(), surface.id_N()):
                raise RuntimeError(
                    "ContactForceSensor: the geometry is in hydroelastic contact, which this sensor does not sum; "
                    "give the probe point-contact properties (no hydroelastic type) or extend the sensor"
                )
        total = np.zeros(4)
        for k in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(k)
            pair = info.point_pair()
            # contact_force() is the force on body B, applied at the contact point, in world.
            if pair.id_B == self._geometry:
                total[:3] += info.contact_force()
                total[3] = 1.0
            elif pair.id_A == self._geometry:
                total[:3] -= info.contact_force()
                total[3] = 1.0
        value.set_value(total)


class ProbeContactTruth:
    """The contact force on a link's probe, recovered from the link's generalized contact forces.

    Where one body B of those the link's joints move (its segments and whatever is welded to them) carries
    collision geometry, and one geometry (the probe), every contact force on the link acts on B, so the link's
    generalized contact forces are τ = J_Bᵀ F, J_B (6 × n_link) the columns of B's spatial Jacobian at its origin
    (world, [ω; v]) for the link's velocities and F = [m; f] the contact wrench on B about that point (the force f
    is the same about any point). With the link's joints giving B all six directions of motion (J_B of rank 6: the
    lumped link's nodes do), F is τ's exact least-squares solution, and f the force that `ContactForceSensor` sums
    (to round-off: a test). Runs log the plant's positions and τ, both C++ ports, and call `forces` after the run.

    `for_link(plant, model_instance)` returns None where that premise does not hold (no collision geometry on the
    link, or more than one), so that the caller keeps `ContactForceSensor`.
    """

    def __init__(self, plant: MultibodyPlant, model_instance: ModelInstanceIndex, body: RigidBody) -> None:
        self._plant = plant
        self._body = body
        self._context = plant.CreateDefaultContext()
        every = np.arange(plant.num_velocities(), dtype=float)
        self._columns = plant.GetVelocitiesFromArray(model_instance, every).astype(int)  # the link's, in v

    @classmethod
    def for_link(cls, plant: MultibodyPlant, model_instance: ModelInstanceIndex) -> ProbeContactTruth | None:
        """For the finalised `plant`'s link `model_instance` (`AddFlexibleLink`'s), or None (class docstring)."""
        joints = [j for j in plant.GetJointIndices(model_instance) if plant.get_joint(j).num_velocities() > 0]
        if not joints:
            return None
        bodies = [plant.get_body(b) for b in plant.GetBodiesKinematicallyAffectedBy(joints)]
        carriers = [body for body in bodies if plant.GetCollisionGeometriesForBody(body)]
        if len(carriers) != 1 or len(plant.GetCollisionGeometriesForBody(carriers[0])) != 1:
            return None
        return cls(plant, model_instance, carriers[0])

    def forces(self, positions: np.ndarray, generalized: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(f_W (n, 3), N: the force on the probe, world; in_contact (n, 1): 1 where a contact force acts) from the
        plant's positions (n, n_q) and the link's generalized contact forces (n, n_link) at the same instants."""
        positions, generalized = np.atleast_2d(positions), np.atleast_2d(generalized)
        f_W = np.zeros((len(generalized), 3))
        in_contact = np.zeros((len(generalized), 1))
        world = self._plant.world_frame()
        for k in np.flatnonzero(np.any(generalized != 0.0, axis=1)):
            self._plant.SetPositions(self._context, positions[k])
            J = self._plant.CalcJacobianSpatialVelocity(
                self._context, JacobianWrtVariable.kV, self._body.body_frame(), np.zeros(3), world, world
            )[:, self._columns]
            f_W[k] = np.linalg.lstsq(J.T, generalized[k], rcond=None)[0][3:]
            in_contact[k] = 1.0
        return f_W, in_contact
