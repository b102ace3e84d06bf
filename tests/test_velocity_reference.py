"""A second-order skill on the WAM: the velocity reference integrates its acceleration."""

import warnings

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from hsmm_drake.systems.velocity_reference import VelocityReference


def test_the_reference_integrates_the_acceleration_from_rest():
    ref = VelocityReference(2, 0.01)
    context = ref.CreateDefaultContext()
    ref.get_input_port().FixValue(context, [1.0, -2.0])
    simulator = Simulator(ref, context)
    simulator.AdvanceTo(0.105)                      # updates at 0, 0.01, ..., 0.10
    np.testing.assert_allclose(ref.get_output_port().Eval(simulator.get_context()), [0.11, -0.22], atol=1e-12)
    with pytest.raises(ValueError, match="n_dims"):
        VelocityReference(0, 0.01)
    with pytest.raises(ValueError, match="period"):
        VelocityReference(2, 0.0)
    with pytest.raises(ValueError, match="u0"):
        VelocityReference(2, 0.01, u0=[0.0])
    bad = ref.CreateDefaultContext()
    ref.get_input_port().FixValue(bad, [np.nan, 0.0])
    with pytest.raises(RuntimeError, match="not finite"):
        Simulator(ref, bad).AdvanceTo(0.02)


def test_a_second_order_skill_drives_the_wam_along_its_own_rollout():
    """Learned at the second order from the melody's demonstrations, tHSMM drives the compliant
    arm through the velocity reference: the hand follows the skill's kinematic rollout within a
    couple of centimetres (the arm's tracking error) and ends at the goal."""
    from hsmm_drake.scenes import robot_task
    from hsmm_drake.scenes.melody import MelodyTask
    from hsmm_drake.skill import Skill

    task = MelodyTask()
    c = task.config
    positions, period = robot_task.record_demonstrations(task)
    sampled = [np.asarray(x, dtype=float)[::c.downsample] for x in positions]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        skill = Skill.fit(sampled, period * c.downsample, c.n_states, order=2, stability="via_points",
                          banks="shared", hsmm_options={"reg": 1e-4, "reg_scale": 1.0})
    built = robot_task.build_run(task, skill, "thsmm")
    assert built.diagram.HasSubsystemNamed("velocity_reference")
    result = robot_task.run(task, skill, "thsmm")
    t, X = result.times, result.positions
    point, _ = skill.rollout("thsmm", X[0], int(t[-1] / skill.dt) + 1)
    on_time = np.column_stack([np.interp(np.arange(len(point)) * skill.dt, t, X[:, k]) for k in range(3)])
    gap = np.linalg.norm(on_time - point, axis=1)
    assert gap.max() < 0.03 and gap.mean() < 0.01
    assert np.linalg.norm(X[-1] - skill.goal) < 0.01
