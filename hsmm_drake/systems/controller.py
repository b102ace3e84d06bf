"""Gravity-compensated, actively compliant Cartesian velocity tracking for the WAM.

Section IV of Calinon et al. (IROS 2011): the arm is gravity compensated and tracks the desired
Cartesian path with a force command F = m * xdd_d, where m is a virtual mass and the desired
acceleration xdd_d comes from numerical differentiation of the desired velocity. Low gains keep
the robot compliant, so that a person can stop it by holding its end effector.

The control law, evaluated in the periodic update of every control period h (u = desired
velocity, J = [J_w; J_v] the 6 x n spatial Jacobian of the end-effector point E, M the mass
matrix incl. rotor inertia)::

    a_n    = (u_n - u_{n-1}) / h                      numerical derivative (paper)
    a_f    = a_f,prev + beta * (a_n - a_f,prev)       first-order low pass, beta = h / (tau + h)
    xdd_d  = clip(a_f, a_max) + k_v * (u - J_v v)     plus low-gain velocity feedback
    F      = clip(m * xdd_d, F_max)                   Cartesian force command (paper)
    T      = k_R * e_R - d_R * (J_w v)                soft orientation hold,
                                                      e_R = vee(skew(R_d R^T))
    tau_0  = k_q * (q_0 - q) - d_q * v                posture, projected into the null space:
    N^T    = I - J^T (Lambda J M^-1),  Lambda = (J M^-1 J^T)^-1   (dynamically consistent)
    tau    = -tau_g(q) + C(q, v) v + J^T [T; F] + N^T tau_0 - d_j * v,
    tau    = clip(tau, -tau_max, tau_max)             effort limits of the plant's actuators
    tau_i  = (1 - s_i) tau_i - s_i sign(v_i) tau_max,i   speed governor, s_i = clip((|v_i| / vmax_i - a)
                                                      / (b - a), 0, 1): between a and b of its velocity
                                                      limit a joint is braked, at b with all its effort

Stalled against contact. The law knows nothing of the scene: a push can lodge the end effector
against the table's edge or a button, where friction holds it against the bounded force F_max
while the field keeps pulling it into the obstacle. When |F| (before its bound) has exceeded
``stall_force`` and the end effector been slower than ``stall_speed`` for ``stall_time``
seconds, the controller takes the direction n = -F / |F| (the contact's reaction: it points out
of the obstacle, within the friction cone around its normal) and backs off along n and upwards
(against gravity: a table scene's obstacles lie below its free space) at ``backoff_speed`` for
``backoff_time``; then, for
``slide_time``, while the command still points into the obstacle (u . n < 0, or into the one met
before during the same recovery) it climbs at ``climb_speed`` instead, and follows the command as
soon as that points away. When the slide ends, the command returns to the field's at
``max_acceleration`` rather than in one step (a step into a hand that holds the arm loaded it with
35 N where 30 N is the bound). The stall time is longer than a person's hold of the experiments
(1.1-1.5 s); a hold longer than it is a stall too, and the arm then eases off the hand.

With zero gains (``CompliantControllerConfig.gravity_compensation_only()``) the output is the
gravity compensation alone: the arm floats and can be guided by hand (kinesthetic teaching).

Timing. The torque is computed in the periodic update, stored in discrete state together with
u_n and a_f, and held until the next update (a sampled controller, as on the real robot): the
numerical derivative and the torque then always see the same state and command. This matters
with Drake's MultibodyPlant (1.51), whose step is an unrestricted update: it runs before the
discrete updates of the same instant, so the update at t_n already reads the plant state of
t_n + h and the torque it stores is the one the next plant step uses, without delay.
"""

import math
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, JacobianWrtVariable
from pydrake.systems.framework import LeafSystem, ValueProducer

from hsmm_drake import _validate
from hsmm_drake.models import find_frame
from hsmm_drake.systems._control_law import compliant_torque


STALL_STATE_SIZE = 11


@dataclass
class CompliantControllerConfig:
    """Gains of :class:`CartesianCompliantController` (SI units; loadable from YAML)."""

    virtual_mass: float = 3.0
    """m in F = m * xdd_d (kg)."""
    velocity_gain: float = 25.0
    """k_v (1/s): low-gain feedback on the Cartesian velocity error; m * k_v is the damping."""
    acceleration_filter_time: float = 0.02
    """tau (s) of the low pass on the numerical derivative; 0 disables the filter."""
    max_acceleration: float = 4.0
    """Bound (m/s^2) on the norm of the differentiated feed-forward acceleration."""
    max_force: float = 21.0
    """Bound (N) on the norm of F, so that a hand pushing with more than this stops the arm. With
    the orientation, posture and damping terms on top, holding the arm still takes about 30 N at
    most once the hand has caught it (tests/benchmarks/bench_soak.py --seeds 0-9: up to 29.1 N,
    30.2 N in one seed under HSMM; 25 N here gave 32 N)."""
    orientation_stiffness: float = 6.0
    """k_R (N m / rad) of the soft orientation hold."""
    orientation_damping: float = 0.15
    """d_R (N m s / rad)."""
    posture_stiffness: float = 2.0
    """k_q (N m / rad) of the null-space posture term."""
    posture_damping: float = 1.0
    """d_q (N m s / rad) of the null-space posture term."""
    joint_damping: list[float] = field(
        default_factory=lambda: [0.2, 0.2, 0.1, 0.1, 0.02, 0.02, 0.002])
    """d_j (N m s / rad), one per joint, on top of the physical joint friction."""
    speed_governor: list[float] = field(default_factory=lambda: [0.6, 0.8])
    """[a, b]: fractions of each joint's velocity limit between which the governor brakes it
    (at b with the joint's full effort, whatever the law asks); empty: no governor. A push of
    60 N drove joints to 3x their limits without it; a real WAM faults beyond its limits."""
    stall_time: float = 2.0
    """(s) F saturated and the end effector slower than ``stall_speed`` this long is a stall
    against contact (module docstring); 0: no stall reaction."""
    stall_speed: float = 0.01
    """(m/s) below this the end effector makes no progress."""
    stall_force: float = 10.0
    """(N) a force command above this with no progress is a stall (friction can hold the end
    effector against less than ``max_force``: 15 N on a button's cap in the soak)."""
    backoff_speed: float = 0.05
    """(m/s) of the back-off along the contact's reaction after a stall."""
    backoff_time: float = 0.4
    """(s) of the back-off (2 cm at the default speed)."""
    slide_time: float = 3.0
    """(s) after the back-off during which a command into the obstacle is replaced by a climb."""
    climb_speed: float = 0.05
    """(m/s) upwards (world z, against gravity) in place of a command into the obstacle: a table
    scene's obstacles lie below its free space, and a field pointing straight into one has
    nothing to slide along."""
    compensate_gravity: bool = True
    """Add -tau_g(q) (switch off only to show what the compensation does)."""
    compensate_coriolis: bool = True
    """Add the bias term C(q, v) v (inverse dynamics at zero acceleration)."""
    desired_orientation_rpy: list[float] = field(default_factory=list)
    """R_d as roll-pitch-yaw (rad) in world; empty: the orientation at initialization."""
    nominal_posture: list[float] = field(default_factory=list)
    """q_0 (rad); empty: the arm's configuration at initialization."""

    @classmethod
    def gravity_compensation_only(cls) -> "CompliantControllerConfig":
        """The controller 'off': only -tau_g is applied (kinesthetic teaching)."""
        return cls(virtual_mass=0.0, velocity_gain=0.0, orientation_stiffness=0.0,
                   orientation_damping=0.0, posture_stiffness=0.0, posture_damping=0.0,
                   joint_damping=[], compensate_coriolis=False)

    def with_changes(self, **changes) -> "CompliantControllerConfig":
        """A copy with some fields replaced."""
        return replace(self, **changes)


def check_controller_config(c: CompliantControllerConfig, n: int | None) -> None:
    """Every gain finite and in range, every list of the right length (errors name the field;
    ``n`` None: the joint count is not known yet and per-joint lists are checked for values only)."""
    for name in ("virtual_mass", "velocity_gain", "max_acceleration", "max_force", "acceleration_filter_time",
                 "orientation_stiffness", "orientation_damping", "posture_stiffness", "posture_damping",
                 "stall_time", "stall_speed", "stall_force", "backoff_speed", "backoff_time", "slide_time", "climb_speed"):
        _validate.real(name, getattr(c, name), low=0.0)
    for name in ("compensate_gravity", "compensate_coriolis"):
        _validate.flag(name, getattr(c, name))
    for name, size in (("joint_damping", n), ("nominal_posture", n), ("desired_orientation_rpy", 3),
                       ("speed_governor", 2)):
        values = getattr(c, name)
        if len(values):
            _validate.array(name, values, shape=(size,) if size is not None else None, ndim=1,
                            low=0.0 if name == "joint_damping" else None)
    if len(c.speed_governor):
        low, high = (float(v) for v in c.speed_governor)
        if not 0.0 < low < high <= 1.0:
            raise ValueError(f"speed_governor must be [a, b] with 0 < a < b <= 1, got {list(c.speed_governor)}")


class _Kinematics:
    """Everything the torque and the measurements need from one arm state (a cache value)."""

    __slots__ = ("q", "v", "p", "R", "J", "ee_velocity", "tau_feedforward", "M", "plant_context")

    def __init__(self, plant_context=None):
        self.plant_context = plant_context      # the controller plant's, at the state of the rest


class CartesianCompliantController(LeafSystem):
    """Gravity compensation plus compliant tracking of a desired end-effector velocity.

    The control law is written out in the module docstring.

    Input ports:
        state (nq + nv): the arm's measured positions and velocities.
        velocity_command (3): desired end-effector velocity in world (the bank's output).
    Output ports:
        torque (nu): joint torques for the plant's actuation input, saturated at the effort
            limits; a state output (no direct feedthrough), set by the periodic update.
        measured_position (3): end-effector point in world; depends on ``state`` only.
        measured_velocity (3): its velocity in world; depends on ``state`` only.
    Discrete state (group index: content):
        0: [u_n, a_f,n], the last command and filtered derivative;
        1: R_d (row-major 3 x 3), the orientation target (set at initialization);
        2: q_0, the posture target (set at initialization);
        3: tau, the torque held until the next update;
        4: the stall reaction, [stalled (s), back-off left (s), slide left (s), n (3), back-offs, m (3), releasing].

    Both events (initialization, periodic) compute the torque; :meth:`calc_torque` returns
    what an update at the context's inputs would store.

    Args:
        controller_plant: a finalized arm-only plant (nq = nv = nu, base welded where it is in
            the scene), used for gravity, mass matrix, bias term and kinematics.
        end_effector_frame: scoped name of the end-effector frame in ``controller_plant``
            (e.g. ``"pusher::tip"``), or the frame itself.
        config: gains.
        control_period: h (s), the period of the discrete update and of the differentiation.
    """

    def __init__(self, controller_plant: MultibodyPlant, end_effector_frame: str | Frame,
                 config: CompliantControllerConfig | None = None, control_period: float = 0.002):
        super().__init__()
        self._config = config = config or CompliantControllerConfig()
        self._check_plant(controller_plant)
        control_period = _validate.real("control_period", control_period, low=0.0, low_open=True, high=1.0)
        self._plant = controller_plant
        self._frame = (end_effector_frame if isinstance(end_effector_frame, Frame)
                       else find_frame(controller_plant, end_effector_frame))
        self._world = controller_plant.world_frame()
        self._origin = np.zeros(3)
        self._h = float(control_period)
        self._inv_h = 1.0 / self._h
        n = self._n = controller_plant.num_velocities()
        self._set_gains(config, n)
        self._effort = controller_plant.GetEffortUpperLimits()
        if not np.all(np.isfinite(self._effort)):
            raise ValueError("controller_plant must give every actuator a finite effort limit")
        self._speed_limit = np.ascontiguousarray(controller_plant.GetVelocityUpperLimits(), dtype=float)
        if self._governor is not None and not np.all(np.isfinite(self._speed_limit) & (self._speed_limit > 0)):
            raise ValueError("the speed governor needs a finite positive velocity limit on every joint of "
                             "controller_plant (or speed_governor=[])")

        self._state_port = self.DeclareVectorInputPort("state", 2 * n)
        self._command_port = self.DeclareVectorInputPort("velocity_command", 3)
        self._command_memory = self.DeclareDiscreteState(6)
        self._orientation_target = self.DeclareDiscreteState(np.eye(3).ravel())
        self._posture_target = self.DeclareDiscreteState(
            self._q0 if self._q0 is not None else controller_plant.GetDefaultPositions())
        self._torque_state = self.DeclareDiscreteState(controller_plant.num_actuators())
        self._stall_state = self.DeclareDiscreteState(STALL_STATE_SIZE)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(self._h, 0.0, self._update)

        state_ticket = {self.input_port_ticket(self._state_port.get_index())}
        # The controller plant's context lives in this cache entry, so in this system's context
        # (one per simulation, cloned with it), as Drake's own controllers keep theirs, not on
        # the system object; the entry's value also holds what is computed from it.
        self._kinematics = self.DeclareCacheEntry(
            "kinematics", ValueProducer(
                allocate=AbstractValue.Make(_Kinematics(controller_plant.CreateDefaultContext())).Clone,
                calc=self._calc_kinematics),
            prerequisites_of_calc=state_ticket)
        self._torque_port = self.DeclareStateOutputPort("torque", self._torque_state)
        self._position_port = self.DeclareVectorOutputPort(
            "measured_position", 3, self._calc_measured_position,
            prerequisites_of_calc=state_ticket)
        self._velocity_port = self.DeclareVectorOutputPort(
            "measured_velocity", 3, self._calc_measured_velocity,
            prerequisites_of_calc=state_ticket)

    # ------------------------------------------------------------------ setup

    @staticmethod
    def _check_plant(plant: MultibodyPlant) -> None:
        if not plant.is_finalized():
            raise ValueError("controller_plant must be finalized")
        nq, nv, nu = plant.num_positions(), plant.num_velocities(), plant.num_actuators()
        if not (nq == nv == nu and nv > 0):
            raise ValueError(
                f"controller_plant must be a fully actuated arm (nq = nv = nu), got "
                f"nq={nq}, nv={nv}, nu={nu}")

    def _set_gains(self, c: CompliantControllerConfig, n: int) -> None:
        check_controller_config(c, n)
        self._beta = self._h / (c.acceleration_filter_time + self._h)
        self._damping = np.zeros(n)
        if c.joint_damping:
            self._damping = np.asarray(c.joint_damping, dtype=float)
        self._q0 = None
        if c.nominal_posture:
            self._q0 = np.asarray(c.nominal_posture, dtype=float)
        self._R_d = None
        if c.desired_orientation_rpy:
            self._R_d = RollPitchYaw(c.desired_orientation_rpy).ToRotationMatrix().matrix()
        governor = [float(v) for v in c.speed_governor] if c.speed_governor else [0.0, 0.0]
        self._governor = tuple(governor) if c.speed_governor else None
        self._use_null_space = c.posture_stiffness > 0 or c.posture_damping > 0
        use_orientation = c.orientation_stiffness > 0 or c.orientation_damping > 0
        self._gains = np.array([c.virtual_mass, c.velocity_gain, c.max_force,
                                c.orientation_stiffness, c.orientation_damping,
                                c.posture_stiffness, c.posture_damping,
                                float(use_orientation), float(self._use_null_space)] + governor)
        self._no_mass_matrix = np.eye(n)
        self._stall_reaction_on = c.stall_time > 0.0 and c.virtual_mass > 0.0

    # --------------------------------------------------------------- ports

    def get_state_input_port(self):
        return self._state_port

    def get_velocity_command_input_port(self):
        return self._command_port

    def get_torque_output_port(self):
        return self._torque_port

    def get_measured_position_output_port(self):
        return self._position_port

    def get_measured_velocity_output_port(self):
        return self._velocity_port

    @property
    def config(self) -> CompliantControllerConfig:
        return self._config

    @property
    def plant(self) -> MultibodyPlant:
        """The controller's own arm-only plant."""
        return self._plant

    @property
    def control_period(self) -> float:
        return self._h

    @property
    def end_effector_frame(self) -> Frame:
        return self._frame

    # ------------------------------------------------------------ callbacks

    def _calc_kinematics(self, context, abstract_value) -> None:
        """All the state-only quantities, computed once per state on the cached plant context
        (the value is updated in place)."""
        x = self._state_port.Eval(context)
        n = self._n
        kin = abstract_value.get_mutable_value()
        plant, pc = self._plant, kin.plant_context
        plant.SetPositionsAndVelocities(pc, x)
        kin.q, kin.v = x[:n], x[n:]
        X_WE = self._frame.CalcPoseInWorld(pc)
        kin.p = X_WE.translation()
        kin.R = X_WE.rotation().matrix().ravel()
        kin.J = plant.CalcJacobianSpatialVelocity(
            pc, JacobianWrtVariable.kV, self._frame, self._origin, self._world, self._world)
        kin.ee_velocity = kin.J[3:] @ kin.v
        tau = -self._damping * kin.v
        if self._config.compensate_gravity:
            tau -= plant.CalcGravityGeneralizedForces(pc)
        if self._config.compensate_coriolis:
            tau += plant.CalcBiasTerm(pc)
        kin.tau_feedforward = tau
        kin.M = plant.CalcMassMatrix(pc) if self._use_null_space else self._no_mass_matrix

    def _calc_measured_position(self, context, output) -> None:
        output.SetFromVector(self._kinematics.Eval(context).p)

    def _calc_measured_velocity(self, context, output) -> None:
        output.SetFromVector(self._kinematics.Eval(context).ee_velocity)

    def _differentiate(self, u, memory):
        """(a_f, a_ff): the filtered numerical derivative of u and its clipped value.
        Plain floats: for 3-vectors they are several times faster than numpy."""
        p0, p1, p2, a0, a1, a2 = memory.tolist()      # [u_{n-1}; a_f,n-1]
        beta, inv_h = self._beta, self._inv_h
        v0, v1, v2 = u.tolist()
        a0 += beta * ((v0 - p0) * inv_h - a0)
        a1 += beta * ((v1 - p1) * inv_h - a1)
        a2 += beta * ((v2 - p2) * inv_h - a2)
        norm = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        a_f = np.array((a0, a1, a2))
        a_max = self._config.max_acceleration
        return a_f, (a_f if norm <= a_max else a_f * (a_max / norm))

    def _initialize(self, context, discrete_state) -> None:
        """Latch the targets, start the derivative at zero, compute the first torque."""
        kin = self._kinematics.Eval(context)
        u = self._command_port.Eval(context)
        R_d = kin.R if self._R_d is None else self._R_d.ravel()
        q0 = kin.q if self._q0 is None else self._q0
        discrete_state.set_value(self._command_memory, np.concatenate((u, np.zeros(3))))
        discrete_state.set_value(self._orientation_target, R_d)
        discrete_state.set_value(self._posture_target, q0)
        discrete_state.set_value(self._stall_state, np.zeros(STALL_STATE_SIZE))
        discrete_state.set_value(self._torque_state,
                                 self._torque(kin, u, np.zeros(3), R_d, q0))

    def _update(self, context, discrete_state) -> None:
        """Remember u_n and a_f,n and the stall reaction; store the torque for the coming period."""
        kin = self._kinematics.Eval(context)
        u, stall = self._stall_reaction(kin, self._command_port.Eval(context),
                                        context.get_discrete_state(self._command_memory).get_value(),
                                        context.get_discrete_state(self._stall_state).get_value())
        a_f, a_ff = self._differentiate(
            u, context.get_discrete_state(self._command_memory).get_value())
        discrete_state.set_value(self._command_memory, np.concatenate((u, a_f)))
        if stall is not None:
            discrete_state.set_value(self._stall_state, stall)
        discrete_state.set_value(self._torque_state, self._torque(
            kin, u, a_ff,
            context.get_discrete_state(self._orientation_target).get_value(),
            context.get_discrete_state(self._posture_target).get_value()))

    def calc_torque(self, context) -> np.ndarray:
        """The torque an update at this context's state, inputs and memory would store."""
        kin = self._kinematics.Eval(context)
        memory = context.get_discrete_state(self._command_memory).get_value()
        u, _ = self._stall_reaction(kin, self._command_port.Eval(context), memory,
                                    context.get_discrete_state(self._stall_state).get_value())
        _, a_ff = self._differentiate(u, memory)
        return self._torque(kin, u, a_ff,
                            context.get_discrete_state(self._orientation_target).get_value(),
                            context.get_discrete_state(self._posture_target).get_value())

    def stall_state(self, context) -> np.ndarray:
        """[stalled for (s), back-off left (s), slide left (s), n (3), back-offs so far, m (3),
        releasing (1 while the command returns to u after a slide)] (module docstring)."""
        return context.get_discrete_state(self._stall_state).get_value().copy()

    def _stall_reaction(self, kin: _Kinematics, u, memory, stall):
        """(the command the law follows, the new stall state or None when it is unchanged): u
        itself, the back-off along n and up, or the climb (module docstring). Plain floats (a few
        microseconds per update)."""
        c = self._config
        if not self._stall_reaction_on:
            return u, None
        h = self._h
        stalled, backoff, slide, n0, n1, n2, count, m0, m1, m2, release = stall.tolist()
        if backoff > 0.0:                                   # backing off along n, and up
            s = c.backoff_speed
            return (np.array((s * n0, s * n1, s * (n2 + 1.0))),
                    np.array((0.0, backoff - h, slide, n0, n1, n2, count, m0, m1, m2, release)))
        u0, u1, u2 = u.tolist()
        p0, p1, p2, a0, a1, a2 = memory.tolist()
        if slide > 0.0:                                     # climb while the field still points into it
            if u0 * n0 + u1 * n1 + u2 * n2 < 0.0 or u0 * m0 + u1 * m1 + u2 * m2 < 0.0:
                u0, u1, u2 = 0.0, 0.0, c.climb_speed
                u = np.array((u0, u1, u2))
            slide -= h
            release = 1.0 if slide <= 0.0 else release
        elif release > 0.0:                                 # hand back to u at max_acceleration, not in a step
            d0, d1, d2 = u0 - p0, u1 - p1, u2 - p2
            gap, step = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), c.max_acceleration * h
            if gap > step:
                k = step / gap
                u0, u1, u2 = p0 + k * d0, p1 + k * d1, p2 + k * d2
                u = np.array((u0, u1, u2))
            else:
                release = 0.0
        # F before its bound, as the law computes it from the command it follows
        beta, inv_h = self._beta, self._inv_h
        a0 += beta * ((u0 - p0) * inv_h - a0)
        a1 += beta * ((u1 - p1) * inv_h - a1)
        a2 += beta * ((u2 - p2) * inv_h - a2)
        norm_a = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        if norm_a > c.max_acceleration:
            k = c.max_acceleration / norm_a
            a0, a1, a2 = a0 * k, a1 * k, a2 * k
        V0, V1, V2 = kin.ee_velocity.tolist()
        m, k_v = c.virtual_mass, c.velocity_gain
        f0, f1, f2 = m * (a0 + k_v * (u0 - V0)), m * (a1 + k_v * (u1 - V1)), m * (a2 + k_v * (u2 - V2))
        force = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
        speed = math.sqrt(V0 * V0 + V1 * V1 + V2 * V2)
        if not (force > c.stall_force and speed < c.stall_speed):
            if stalled == 0.0 and stall[2] == 0.0 and stall[10] == release:
                return u, None                              # the common case: nothing to remember
            stalled = 0.0
        else:
            stalled += h
        if stalled >= c.stall_time:                         # a stall: back off along the reaction
            if slide > 0.0:                                 # still beside the last obstacle: keep it too
                m0, m1, m2 = n0, n1, n2
            else:
                m0 = m1 = m2 = 0.0
            n0, n1, n2 = -f0 / force, -f1 / force, -f2 / force
            s = c.backoff_speed
            return (np.array((s * n0, s * n1, s * n2)),        # (upwards from the next update on)
                    np.array((0.0, c.backoff_time - h, c.slide_time, n0, n1, n2, count + 1.0, m0, m1, m2, 0.0)))
        return u, np.array((stalled, 0.0, max(slide, 0.0), n0, n1, n2, count, m0, m1, m2, release))

    def _torque(self, kin: _Kinematics, u, a_ff, R_d, q0) -> np.ndarray:
        """The control law of the module docstring, saturated at the effort limits."""
        if not math.isfinite(u[0] + u[1] + u[2]):
            raise ValueError(f"CartesianCompliantController: input 'velocity_command' is not finite: {u}")
        try:
            tau = compliant_torque(kin.J, kin.M, kin.tau_feedforward, kin.R, R_d, kin.q, q0,
                                   kin.v, u, a_ff, self._gains, self._effort, self._speed_limit)
        except ValueError as err:       # a mass matrix that is not positive definite
            raise RuntimeError(f"CartesianCompliantController: {err}") from None
        return tau
