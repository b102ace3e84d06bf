"""PerturbationForceSource against its formula, and the validation of perturbation schedules."""

import numpy as np
import pytest
from pydrake.multibody.parsing import LoadModelDirectives, ProcessModelDirectives
from pydrake.multibody.plant import MultibodyPlant

from hsmm_drake import models
from hsmm_drake.systems.perturbation import (PerturbationConfig, PerturbationForceSource,
                                             validate_perturbations)

H = 0.002


@pytest.fixture(scope="module")
def plant():
    plant = MultibodyPlant(H)
    ProcessModelDirectives(LoadModelDirectives(models.resolve_url(models.WAM_ON_TABLE_URL)),
                           plant, models.make_parser(plant))
    plant.Finalize()
    return plant


def fix_plant_outputs(plant, dut, context, x):
    """Feeds the body poses and velocities of the plant at state x; returns p_E, v_E."""
    pc = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(pc, x)
    dut.get_body_poses_input_port().FixValue(context, plant.get_body_poses_output_port().Eval(pc))
    dut.get_body_spatial_velocities_input_port().FixValue(
        context, plant.get_body_spatial_velocities_output_port().Eval(pc))
    tip = plant.GetFrameByName("tip")
    return (tip.CalcPoseInWorld(pc).translation(),
            tip.CalcSpatialVelocityInWorld(pc).translational())


def make_dut(plant, perturbations, x=None, seed=0):
    dut = PerturbationForceSource(plant, "pusher::tip", perturbations, H)
    context = dut.CreateDefaultContext()
    rng = np.random.default_rng(seed)
    if x is None:
        x = np.r_[[0, 0.6, 0, 1.6, 0, 0.9, 0] + rng.normal(0, 0.1, 7), rng.normal(0, 0.5, 7)]
    p, v = fix_plant_outputs(plant, dut, context, x)
    return dut, context, p, v


def test_ports(plant):
    dut, context, _, _ = make_dut(plant, [])
    assert dut.get_force_output_port().size() == 3
    assert dut.GetOutputPort("spatial_forces") is dut.get_spatial_forces_output_port()
    assert dut.get_spatial_forces_output_port().Eval(context) == []
    np.testing.assert_array_equal(dut.get_force_output_port().Eval(context), np.zeros(3))


def test_push_is_constant_force_on_end_effector(plant):
    push = PerturbationConfig(kind="push", start=0.5, duration=0.5, direction=[0, 3, 4],
                              magnitude=30.0)
    dut, context, _, _ = make_dut(plant, [push])
    for t, expected in [(0.49, [0, 0, 0]), (0.5, [0, 18, 24]), (0.99, [0, 18, 24]),
                        (1.0, [0, 0, 0])]:
        context.SetTime(t)
        np.testing.assert_allclose(dut.get_force_output_port().Eval(context), expected)
    context.SetTime(0.7)
    (applied,) = dut.get_spatial_forces_output_port().Eval(context)
    assert applied.body_index == plant.GetBodyByName("tip").index()
    np.testing.assert_array_equal(applied.p_BoBq_B, np.zeros(3))
    np.testing.assert_allclose(applied.F_Bq_W.translational(), [0, 18, 24])
    np.testing.assert_array_equal(applied.F_Bq_W.rotational(), np.zeros(3))


def test_simultaneous_pushes_add_up(plant):
    pushes = [PerturbationConfig(kind="push", start=0.0, duration=1.0, direction=[1, 0, 0],
                                 magnitude=5.0),
              PerturbationConfig(kind="push", start=0.5, duration=1.0, direction=[0, 0, -2],
                                 magnitude=10.0)]
    dut, context, _, _ = make_dut(plant, pushes)
    context.SetTime(0.75)
    np.testing.assert_allclose(dut.get_force_output_port().Eval(context), [5, 0, -10])


def test_hold_latches_anchor_then_springs_back(plant):
    hold = PerturbationConfig(kind="hold", start=0.3, duration=1.1, stiffness=4000.0,
                              damping=50.0)
    dut, context, p0, v0 = make_dut(plant, [hold])
    context.SetTime(0.2)
    np.testing.assert_array_equal(dut.get_force_output_port().Eval(context), np.zeros(3))
    context.SetTime(0.3)  # first instant: the anchor is where the hand is, only damping acts
    np.testing.assert_allclose(dut.get_force_output_port().Eval(context), -50.0 * v0)
    updated = dut.EvalUniquePeriodicDiscreteUpdate(context)
    np.testing.assert_allclose(updated.get_vector(0).get_value(), p0)
    np.testing.assert_array_equal(updated.get_vector(1).get_value(), [1.0])
    context.SetDiscreteState(updated)
    x1 = np.r_[[0.1, 0.7, 0, 1.5, 0, 0.8, 0], np.full(7, 0.2)]
    p1, v1 = fix_plant_outputs(plant, dut, context, x1)
    context.SetTime(1.0)
    np.testing.assert_allclose(dut.get_force_output_port().Eval(context),
                               4000.0 * (p0 - p1) - 50.0 * v1, rtol=1e-12)
    np.testing.assert_allclose(dut.EvalUniquePeriodicDiscreteUpdate(context)
                               .get_vector(0).get_value(), p0)  # latched once
    context.SetTime(1.41)
    np.testing.assert_array_equal(dut.get_force_output_port().Eval(context), np.zeros(3))


def test_no_update_event_without_holds(plant):
    dut, _, _, _ = make_dut(plant, [PerturbationConfig(kind="push", magnitude=1.0)])
    assert dut.GetUniquePeriodicDiscreteUpdateAttribute() is None
    dut, _, _, _ = make_dut(plant, [PerturbationConfig(kind="hold")])
    assert dut.GetUniquePeriodicDiscreteUpdateAttribute().period_sec() == H


def test_slow_down_is_viscous_drag(plant):
    drag = PerturbationConfig(kind="slow_down", start=0.2, duration=0.5, damping=80.0)
    push = PerturbationConfig(kind="push", start=0.0, duration=1.0, direction=[0, 0, 1],
                              magnitude=2.0)
    dut, context, _, v = make_dut(plant, [drag, push])
    context.SetTime(0.1)
    np.testing.assert_allclose(dut.get_force_output_port().Eval(context), [0, 0, 2])
    context.SetTime(0.4)
    np.testing.assert_allclose(dut.get_force_output_port().Eval(context), [0, 0, 2] - 80.0 * v,
                               rtol=1e-12)
    context.SetTime(0.7)
    np.testing.assert_allclose(dut.get_force_output_port().Eval(context), [0, 0, 2])
    assert dut.GetUniquePeriodicDiscreteUpdateAttribute() is None     # nothing to latch


def test_displacement_moves_the_anchor_along_its_offset_then_lets_go(plant):
    move = PerturbationConfig(kind="displacement", start=0.5, duration=0.4, stiffness=3000.0,
                              damping=30.0, offset=[0.0, 0.08, -0.04])
    dut, context, p0, v0 = make_dut(plant, [move])
    context.SetTime(0.5)
    np.testing.assert_allclose(dut.get_force_output_port().Eval(context), -30.0 * v0)
    updated = dut.EvalUniquePeriodicDiscreteUpdate(context)
    np.testing.assert_allclose(updated.get_vector(0).get_value(), p0)
    context.SetDiscreteState(updated)
    context.SetTime(0.8)                                   # three quarters of the way
    anchor = p0 + 0.75 * np.array([0.0, 0.08, -0.04])
    np.testing.assert_allclose(dut.get_force_output_port().Eval(context),
                               3000.0 * (anchor - p0) - 30.0 * v0, rtol=1e-9)
    context.SetTime(0.9)
    np.testing.assert_array_equal(dut.get_force_output_port().Eval(context), np.zeros(3))


@pytest.mark.parametrize("perturbations, message", [
    ([PerturbationConfig(kind="slow_down", damping=0.0)], "damping"),
    ([PerturbationConfig(kind="displacement", offset=[0, 1])], "offset"),
    ([PerturbationConfig(kind="displacement", offset=[0, float("inf"), 0])], "offset"),
    ([PerturbationConfig(kind="hold", start=0.0, duration=1.0),
      PerturbationConfig(kind="displacement", start=0.5, offset=[0.1, 0, 0])], "overlap"),
    ([PerturbationConfig(kind="shove")], "unknown kind"),
    ([PerturbationConfig(duration=0.0)], "duration"),
    ([PerturbationConfig(start=-1.0)], "start"),
    ([PerturbationConfig(start=float("nan"))], "start"),
    ([PerturbationConfig(stiffness=0.0)], "stiffness"),
    ([PerturbationConfig(kind="push", direction=[0, 0, 0])], "direction"),
    ([PerturbationConfig(kind="push", direction=[1, 0])], "direction"),
    ([PerturbationConfig(kind="push", magnitude=-3.0)], "magnitude"),
    ([PerturbationConfig(start=0.0, duration=1.0), PerturbationConfig(start=0.5)], "overlap"),
])
def test_bad_schedule_raises(plant, perturbations, message):
    with pytest.raises(ValueError, match=message):
        validate_perturbations(perturbations)
    with pytest.raises(ValueError, match=message):
        PerturbationForceSource(plant, "pusher::tip", perturbations)


def test_touching_holds_are_allowed(plant):
    validate_perturbations([PerturbationConfig(start=0.0, duration=1.0),
                            PerturbationConfig(start=1.0, duration=1.0)])
    with pytest.raises(ValueError, match="not found"):
        PerturbationForceSource(plant, "pusher::nothing", [])
