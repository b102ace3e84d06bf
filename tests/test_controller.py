"""CartesianCompliantController against its formula (FixValue inputs, compare outputs)."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable

from hsmm_drake import models
from hsmm_drake.models import find_frame
from hsmm_drake.systems.controller import CartesianCompliantController, CompliantControllerConfig

READY = np.array([0, 0.6, 0, 1.6, 0, 0.9, 0])
H = 0.002


def make_arm_plant(finalize=True):
    plant = MultibodyPlant(0.0)
    parser = models.make_parser(plant)
    wam = parser.AddModelsFromUrl(models.WAM_URL)[0]
    pusher = parser.AddModelsFromUrl(models.PUSHER_URL)[0]
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link", wam),
                     RigidTransform([-0.5, 0, 0.75]))
    plant.WeldFrames(plant.GetFrameByName("tool_plate", wam),
                     plant.GetFrameByName("pusher", pusher))
    if finalize:
        plant.Finalize()
    return plant


@pytest.fixture(scope="module")
def plant():
    return make_arm_plant()


def make_dut(plant, config=None, x=None, u=(0.0, 0.0, 0.0)):
    dut = CartesianCompliantController(plant, "pusher::tip", config, H)
    context = dut.CreateDefaultContext()
    x = np.r_[READY, np.zeros(7)] if x is None else x
    dut.get_state_input_port().FixValue(context, x)
    dut.get_velocity_command_input_port().FixValue(context, np.asarray(u, float))
    return dut, context


def vee_skew(S):
    return 0.5 * np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]])


def expected_torque(plant, config, x, u, memory, R_d, q0):
    """The control law of the module docstring, written out with dense numpy algebra."""
    c = config
    context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(context, x)
    q, v = x[:7], x[7:]
    frame, world = plant.GetFrameByName("tip"), plant.world_frame()
    J = plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, frame, np.zeros(3),
                                          world, world)
    R = frame.CalcPoseInWorld(context).rotation().matrix()
    M = plant.CalcMassMatrix(context)
    beta = H / (c.acceleration_filter_time + H)
    a_f = memory[3:] + beta * ((u - memory[:3]) / H - memory[3:])
    a_ff = a_f * min(1.0, c.max_acceleration / max(np.linalg.norm(a_f), 1e-300))
    F = c.virtual_mass * (a_ff + c.velocity_gain * (u - J[3:] @ v))
    F *= min(1.0, c.max_force / max(np.linalg.norm(F), 1e-300))
    T = c.orientation_stiffness * vee_skew(R_d @ R.T) - c.orientation_damping * (J[:3] @ v)
    M_inv = np.linalg.inv(M)
    Lam = np.linalg.inv(J @ M_inv @ J.T + 1e-6 * np.eye(6))  # the controller's regularization
    N_T = np.eye(7) - J.T @ Lam @ J @ M_inv
    tau = (-plant.CalcGravityGeneralizedForces(context) + plant.CalcBiasTerm(context)
           + J.T @ np.r_[T, F]
           + N_T @ (c.posture_stiffness * (q0 - q) - c.posture_damping * v)
           - np.asarray(c.joint_damping) * v)
    limit = plant.GetEffortUpperLimits()
    return np.clip(tau, -limit, limit), J, R


def test_ports_and_feedthrough(plant):
    dut, _ = make_dut(plant)
    assert dut.get_state_input_port().size() == 14
    assert dut.get_velocity_command_input_port().size() == 3
    assert dut.get_torque_output_port().size() == 7
    assert dut.get_measured_position_output_port().size() == 3
    assert dut.get_measured_velocity_output_port().size() == 3
    assert dut.GetInputPort("velocity_command") is dut.get_velocity_command_input_port()
    command = dut.get_velocity_command_input_port().get_index()
    state = dut.get_state_input_port().get_index()
    for out in (dut.get_measured_position_output_port(), dut.get_measured_velocity_output_port()):
        assert not dut.HasDirectFeedthrough(command, out.get_index())
        assert dut.HasDirectFeedthrough(state, out.get_index())
    for inp in (command, state):  # the torque is sampled: a state output
        assert not dut.HasDirectFeedthrough(inp, dut.get_torque_output_port().get_index())


def test_gravity_compensation_only_is_minus_tau_g(plant):
    rng = np.random.default_rng(0)
    config = CompliantControllerConfig.gravity_compensation_only()
    for _ in range(5):
        q = rng.uniform(-1.0, 1.0, 7)
        x = np.r_[q, rng.normal(0, 0.3, 7)]
        dut, context = make_dut(plant, config, x, u=rng.normal(size=3))
        dut.ExecuteInitializationEvents(context)
        pc = plant.CreateDefaultContext()
        plant.SetPositions(pc, q)
        tau = dut.calc_torque(context)
        np.testing.assert_allclose(tau, -plant.CalcGravityGeneralizedForces(pc), atol=1e-12)


def test_measured_position_and_velocity_are_forward_kinematics(plant):
    rng = np.random.default_rng(1)
    x = np.r_[READY + rng.normal(0, 0.2, 7), rng.normal(0, 0.5, 7)]
    dut, context = make_dut(plant, x=x)
    pc = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(pc, x)
    frame = find_frame(plant, "pusher::tip")
    np.testing.assert_allclose(dut.get_measured_position_output_port().Eval(context),
                               frame.CalcPoseInWorld(pc).translation(), atol=1e-14)
    v_expected = frame.CalcSpatialVelocityInWorld(pc).translational()
    np.testing.assert_allclose(dut.get_measured_velocity_output_port().Eval(context),
                               v_expected, atol=1e-12)


def test_torque_matches_control_law(plant):
    """Latch targets and memory at (x0, u0), then evaluate at (x1, u1)."""
    rng = np.random.default_rng(2)
    config = CompliantControllerConfig()
    for _ in range(4):
        x0 = np.r_[READY + rng.normal(0, 0.1, 7), np.zeros(7)]
        u0 = rng.normal(0, 0.1, 3)
        dut, context = make_dut(plant, config, x0, u0)
        dut.ExecuteInitializationEvents(context)
        pc = plant.CreateDefaultContext()
        plant.SetPositions(pc, x0[:7])
        R_d = plant.GetFrameByName("tip").CalcPoseInWorld(pc).rotation().matrix()
        x1 = np.r_[x0[:7] + rng.normal(0, 0.05, 7), rng.normal(0, 0.3, 7)]
        u1 = u0 + rng.normal(0, 0.002, 3)
        dut.get_state_input_port().FixValue(context, x1)
        dut.get_velocity_command_input_port().FixValue(context, u1)
        expected, _, _ = expected_torque(plant, config, x1, u1, np.r_[u0, 0, 0, 0], R_d,
                                         x0[:7])
        np.testing.assert_allclose(dut.calc_torque(context), expected,
                                   rtol=1e-9, atol=1e-9)


def test_update_remembers_command_and_filtered_derivative(plant):
    config = CompliantControllerConfig(acceleration_filter_time=0.01)
    dut, context = make_dut(plant, config, u=[0.1, 0.0, 0.0])
    dut.ExecuteInitializationEvents(context)
    dut.get_velocity_command_input_port().FixValue(context, [0.1, 0.002, 0.0])
    updated = dut.EvalUniquePeriodicDiscreteUpdate(context)
    beta = H / (0.01 + H)
    np.testing.assert_allclose(updated.get_vector(0).get_value(),
                               [0.1, 0.002, 0.0, 0.0, beta * 0.002 / H, 0.0], atol=1e-12)
    np.testing.assert_allclose(updated.get_vector(3).get_value(), dut.calc_torque(context),
                               atol=1e-12)
    context.SetDiscreteState(updated)
    np.testing.assert_allclose(dut.get_torque_output_port().Eval(context),
                               updated.get_vector(3).get_value(), atol=0)


def test_initialization_stores_first_torque_without_derivative_kick(plant):
    dut, context = make_dut(plant, u=[0.2, -0.1, 0.05])
    dut.ExecuteInitializationEvents(context)
    np.testing.assert_allclose(context.get_discrete_state(0).get_value(),
                               [0.2, -0.1, 0.05, 0, 0, 0])
    np.testing.assert_allclose(dut.get_torque_output_port().Eval(context),
                               dut.calc_torque(context), atol=1e-12)


def test_feedforward_is_clipped_and_torque_saturates(plant):
    config = CompliantControllerConfig(max_acceleration=1.0, orientation_stiffness=0,
                                       orientation_damping=0, posture_stiffness=0,
                                       posture_damping=0, joint_damping=[0] * 7,
                                       compensate_coriolis=False, velocity_gain=0.0)
    dut, context = make_dut(plant, config)
    dut.ExecuteInitializationEvents(context)
    dut.get_velocity_command_input_port().FixValue(context, [1.0, 0, 0])  # 500 m/s^2 raw
    expected, J, _ = expected_torque(plant, config, np.r_[READY, np.zeros(7)],
                                     np.array([1.0, 0, 0]), np.zeros(6), np.eye(3), READY)
    tau = dut.calc_torque(context)
    np.testing.assert_allclose(tau, expected, atol=1e-9)
    pc = plant.CreateDefaultContext()
    plant.SetPositions(pc, READY)
    beta = H / (config.acceleration_filter_time + H)
    assert beta * 1.0 / H > 10 * config.max_acceleration  # so a_ff is the clipped value
    np.testing.assert_allclose(
        tau, -plant.CalcGravityGeneralizedForces(pc) + J[3:].T @ (config.virtual_mass
                                                                * np.array([1.0, 0, 0])),
        atol=1e-9)
    big = CompliantControllerConfig(virtual_mass=1000.0, max_force=1e4)
    dut, context = make_dut(plant, big, u=[5.0, -5.0, 5.0])
    limit = plant.GetEffortUpperLimits()
    tau = dut.calc_torque(context)
    assert np.all(np.abs(tau) <= limit + 1e-12)
    assert np.any(np.isclose(np.abs(tau), limit))


def test_cartesian_force_is_bounded(plant):
    """However fast the command, |F| <= max_force: a firm hand always stops the arm."""
    config = CompliantControllerConfig(orientation_stiffness=0, orientation_damping=0,
                                       posture_stiffness=0, posture_damping=0,
                                       joint_damping=[0] * 7, compensate_coriolis=False,
                                       max_force=20.0)
    dut, context = make_dut(plant, config, u=[2.0, -1.0, 0.5])
    dut.ExecuteInitializationEvents(context)
    pc = plant.CreateDefaultContext()
    plant.SetPositions(pc, READY)
    tau = dut.calc_torque(context) + plant.CalcGravityGeneralizedForces(pc)
    J_v = plant.CalcJacobianTranslationalVelocity(pc, JacobianWrtVariable.kV,
                                                  plant.GetFrameByName("tip"), np.zeros(3),
                                                  plant.world_frame(), plant.world_frame())
    F = np.linalg.lstsq(J_v.T, tau, rcond=None)[0]
    np.testing.assert_allclose(F, 20.0 * np.array([2.0, -1.0, 0.5]) / np.sqrt(5.25), atol=1e-9)


def test_null_space_torque_does_not_accelerate_end_effector(plant):
    """With only the posture term, J M^-1 tau_null = 0 (dynamically consistent)."""
    config = CompliantControllerConfig(virtual_mass=0.0, orientation_stiffness=0.0,
                                       orientation_damping=0.0, joint_damping=[],
                                       compensate_coriolis=False, posture_stiffness=5.0,
                                       nominal_posture=list(READY + 0.3))
    x = np.r_[READY, np.full(7, 0.1)]
    dut, context = make_dut(plant, config, x)
    dut.ExecuteInitializationEvents(context)
    pc = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(pc, x)
    tau_null = dut.calc_torque(context) + plant.CalcGravityGeneralizedForces(pc)
    assert np.linalg.norm(tau_null) > 0.1
    frame, world = plant.GetFrameByName("tip"), plant.world_frame()
    J = plant.CalcJacobianSpatialVelocity(pc, JacobianWrtVariable.kV, frame, np.zeros(3),
                                          world, world)
    accel = J @ np.linalg.solve(plant.CalcMassMatrix(pc), tau_null)
    np.testing.assert_allclose(accel, 0.0, atol=1e-5)


def test_configured_targets_override_latching(plant):
    rpy = [np.pi, 0.0, 0.5]
    config = CompliantControllerConfig(desired_orientation_rpy=rpy,
                                       nominal_posture=list(READY + 0.1))
    dut, context = make_dut(plant, config)
    dut.ExecuteInitializationEvents(context)
    R_d = RollPitchYaw(rpy).ToRotationMatrix().matrix()
    np.testing.assert_allclose(context.get_discrete_state(1).get_value(), R_d.ravel())
    np.testing.assert_allclose(context.get_discrete_state(2).get_value(), READY + 0.1)


@pytest.mark.parametrize("changes, message", [
    (dict(joint_damping=[1.0, 2.0]), "joint_damping"),
    (dict(nominal_posture=[0.0]), "nominal_posture"),
    (dict(desired_orientation_rpy=[0.0]), "desired_orientation_rpy"),
    (dict(virtual_mass=-1.0), "virtual_mass"),
    (dict(acceleration_filter_time=-0.1), "acceleration_filter_time"),
    (dict(max_force=-1.0), "max_force"),
])
def test_bad_config_raises(plant, changes, message):
    with pytest.raises(ValueError, match=message):
        CartesianCompliantController(plant, "pusher::tip",
                                     CompliantControllerConfig().with_changes(**changes))


def test_bad_plant_or_frame_raises(plant):
    with pytest.raises(ValueError, match="finalized"):
        CartesianCompliantController(make_arm_plant(finalize=False), "pusher::tip")
    with pytest.raises(ValueError, match="not found|no model instance"):
        CartesianCompliantController(plant, "pusher::no_such_frame")
    with pytest.raises(ValueError, match="no model instance"):
        CartesianCompliantController(plant, "nobody::tip")
    with pytest.raises(ValueError, match="control_period"):
        CartesianCompliantController(plant, "pusher::tip", control_period=0.0)
    free = MultibodyPlant(0.0)
    models.make_parser(free).AddModelsFromUrl(models.PUSHER_URL)
    free.Finalize()
    with pytest.raises(ValueError, match="fully actuated"):
        CartesianCompliantController(free, "pusher::tip")


def _random_law_inputs(rng, n=7):
    A = rng.normal(size=(n, n))
    M = A @ A.T + n * np.eye(n)
    J = rng.normal(size=(6, n))
    R = RollPitchYaw(rng.uniform(-3, 3, 3)).ToRotationMatrix().matrix().ravel()
    R_d = RollPitchYaw(rng.uniform(-3, 3, 3)).ToRotationMatrix().matrix().ravel()
    q, q0, v = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)
    u, a_ff, tau_ff = rng.normal(size=3), rng.normal(size=3), rng.normal(size=n)
    gains = np.array([rng.uniform(0, 5), rng.uniform(0, 30), rng.uniform(1, 30), rng.uniform(0, 8),
                      rng.uniform(0, 1), rng.uniform(0, 3), rng.uniform(0, 2),
                      float(rng.integers(2)), float(rng.integers(2))]
                     + ([0.0, 0.0] if rng.integers(3) == 0 else sorted(rng.uniform(0.05, 1.0, 2))))
    effort = rng.uniform(1, 50, n)
    speed_limit = rng.uniform(0.5, 2.0, n)      # |v| ~ 1: some joints below, inside, above [a, b]
    return J, M, tau_ff, R, R_d, q, q0, v, u, a_ff, gains, effort, speed_limit


def test_speed_governor_brakes_joints_between_its_fractions_of_the_limit():
    """The law with the governor equals the docstring's formula applied to the law without it."""
    from hsmm_drake.systems._control_law import compliant_torque, compliant_torque_numpy
    rng = np.random.default_rng(11)
    for _ in range(100):
        args = list(_random_law_inputs(rng))
        gains, effort, limit, v = args[10], args[11], args[12], args[7]
        gains[9:] = sorted(rng.uniform(0.05, 1.0, 2))
        low, high = gains[9], gains[10]
        free = gains.copy()
        free[9:] = 0.0
        for law in (compliant_torque, compliant_torque_numpy):
            tau = law(*args[:10], free, effort, limit)
            s = np.clip((np.abs(v) / limit - low) / (high - low), 0.0, 1.0)
            np.testing.assert_allclose(law(*args), (1 - s) * tau - s * np.sign(v) * effort, rtol=1e-12, atol=1e-12)
    v[:] = 2.0 * limit                         # beyond b: every joint braked with all its effort
    np.testing.assert_array_equal(compliant_torque(*args), -effort)


def test_compiled_control_law_equals_the_numpy_one_on_random_cases():
    from hsmm_drake.systems._control_law import compliant_torque, compliant_torque_numpy
    rng = np.random.default_rng(7)
    for _ in range(200):
        args = _random_law_inputs(rng)
        np.testing.assert_allclose(compliant_torque(*args), compliant_torque_numpy(*args),
                                   rtol=1e-10, atol=1e-10)
    args = list(_random_law_inputs(rng))
    args[1] = -np.eye(7)                       # a mass matrix that is not positive definite
    args[10][8] = 1.0
    for law in (compliant_torque, compliant_torque_numpy):
        with pytest.raises(ValueError, match="not positive definite"):
            law(*args)


def _advance_updates(dut, context, seconds):
    """Apply the periodic update for ``seconds`` (the arm's state stays as fixed: a stall)."""
    for _ in range(round(seconds / H)):
        context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
        context.SetTime(context.get_time() + H)


def test_a_stall_against_contact_backs_off_along_the_reaction_then_climbs():
    """The arm at rest (as if lodged) under a command that saturates F: after stall_time it backs
    off along -F / |F| and up at backoff_speed, then climbs while the command still points into
    the obstacle, and follows it again once it points away, returning to it at max_acceleration
    (not in a step, which loads a hand holding the arm); a shorter stall (a hold) changes nothing."""
    plant = make_arm_plant()
    config = CompliantControllerConfig(stall_time=0.5, backoff_time=0.1, slide_time=0.2)
    u = np.array([0.3, 0.0, -0.2])                          # m k_v |u| = 27 N > 21 N, the arm does not move
    dut, context = make_dut(plant, config, u=u)
    dut.ExecuteInitializationEvents(context)
    _advance_updates(dut, context, 0.4)
    stalled, backoff, slide, *n, count, _, _, _, _ = dut.stall_state(context)
    assert stalled == pytest.approx(0.4, abs=2 * H) and backoff == 0.0 and slide == 0.0 and count == 0
    np.testing.assert_allclose(context.get_discrete_state(0).get_value()[:3], u)   # the law follows u
    _advance_updates(dut, context, 0.12)
    stalled, backoff, slide, *n, count, _, _, _, _ = dut.stall_state(context)
    np.testing.assert_allclose(n, -u / np.linalg.norm(u), atol=1e-3)   # the reaction of F = m k_v u
    assert backoff > 0.0 and slide == pytest.approx(0.2) and count == 1
    np.testing.assert_allclose(context.get_discrete_state(0).get_value()[:3],
                               config.backoff_speed * (np.array(n) + [0.0, 0.0, 1.0]), atol=1e-12)
    _advance_updates(dut, context, 0.15)                    # the back-off is over: u still points into it
    stalled, backoff, slide, *n, count, _, _, _, _ = dut.stall_state(context)
    assert backoff <= 0.0 and 0.0 < slide < 0.2 and stalled == 0.0
    np.testing.assert_allclose(context.get_discrete_state(0).get_value()[:3], [0.0, 0.0, config.climb_speed])
    away = -0.05 * u                                        # a command away from the obstacle is followed
    dut.get_velocity_command_input_port().FixValue(context, away)
    context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
    np.testing.assert_allclose(context.get_discrete_state(0).get_value()[:3], away, atol=1e-12)
    dut.get_velocity_command_input_port().FixValue(context, u)
    followed = []                                           # the slide ends: back to u at max_acceleration
    while dut.stall_state(context)[2] > 0.0 or dut.stall_state(context)[10] > 0.0:
        context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))
        context.SetTime(context.get_time() + H)
        followed.append(context.get_discrete_state(0).get_value()[:3].copy())
    steps = np.linalg.norm(np.diff(followed, axis=0), axis=1)
    assert steps.max() <= config.max_acceleration * H + 1e-12
    np.testing.assert_allclose(followed[-1], u)
    _advance_updates(dut, context, 0.05)                    # the recovery is over: u again, and a new count
    stalled, backoff, slide, *n, count, _, _, _, release = dut.stall_state(context)
    assert slide == 0.0 and backoff <= 0.0 and release == 0.0 and 0.0 < stalled < 0.2 and count == 1
    np.testing.assert_allclose(context.get_discrete_state(0).get_value()[:3], u)

    held = CompliantControllerConfig()                      # the default: 2 s, longer than the 1.1-1.5 s holds
    dut, context = make_dut(plant, held, u=u)
    dut.ExecuteInitializationEvents(context)
    _advance_updates(dut, context, 1.5)
    assert dut.stall_state(context)[1] == 0.0 and np.allclose(context.get_discrete_state(0).get_value()[:3], u)
    off = CompliantControllerConfig(stall_time=0.0)
    dut, context = make_dut(plant, off, u=u)
    dut.ExecuteInitializationEvents(context)
    _advance_updates(dut, context, 0.1)
    assert not np.any(dut.stall_state(context))
