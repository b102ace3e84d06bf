"""Kinesthetic teaching on the WAM station: the controller is off (gravity compensation only)
and a :class:`~hsmm_drake.systems.teacher.GuidingHand` pulls the end effector along a
:class:`~hsmm_drake.systems.teacher.TeacherPath`, varied between demonstrations as two human
demonstrations differ; the end effector's path is recorded at the control rate."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from ..data import Demonstrations
from ..systems.controller import CompliantControllerConfig
from ..systems.teacher import GuidingHand, HeldReference, Reference, TeacherHold, TeacherPath
from .station import WamScenario, add_force_sources, end_effector_frame, make_wam_station, plant_of


class KinestheticTeacher:
    """Records demonstrations of a :class:`TeacherPath` on the simulated WAM.

    Args:
        path: via points and timing of the task.
        stiffness, damping, rotational_stiffness, rotational_damping: the hand's gains.
        seed: seed of the variation between demonstrations.

    After :meth:`record`: ``references_`` (the hand's reference at the logged times, one
    (N_m, 3) array per demonstration), ``via_points_`` and ``via_times_`` (as varied).
    """

    def __init__(self, path: TeacherPath, stiffness: float = 2000.0, damping: float = 60.0,
                 rotational_stiffness: float = 3.0, rotational_damping: float = 0.1,
                 seed: int | None = 0):
        path.validate()
        self.path = path
        self.hand_gains = dict(stiffness=stiffness, damping=damping,
                               rotational_stiffness=rotational_stiffness,
                               rotational_damping=rotational_damping)
        self.seed = seed

    def sample_path(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """One demonstration's (times (P,), via points (P, 3)): displaced and re-timed."""
        p = self.path
        points = np.asarray(p.via_points, float)
        points = points + p.position_noise * rng.standard_normal(points.shape)
        durations = np.diff(np.r_[0.0, p.times])
        scale = 1.0 + p.timing_noise * np.clip(rng.standard_normal(len(durations)), -3, 3)
        return np.cumsum(durations * scale), points

    def record(self, scenario: WamScenario, n_demos: int = 2, progress=None,
               hold: TeacherHold | None = None) -> Demonstrations:
        """Runs ``n_demos`` demonstrations in the station of ``scenario`` (its perturbations are
        ignored, its grasps act: a held object moves with the arm). Returns the demonstrations,
        ``(positions, period)``: (N_m, 3) end-effector paths sampled every control period.
        ``progress``: called with no argument after each demonstration. ``hold``: the teacher's
        hand is held during each demonstration, which then shows how the task recovers."""
        if n_demos < 1:
            raise ValueError(f"n_demos must be >= 1, got {n_demos}")
        scenario = replace(scenario, perturbations=[],
                           controller=CompliantControllerConfig.gravity_compensation_only())
        builder = DiagramBuilder()
        station = builder.AddNamedSystem("station", make_wam_station(scenario))
        plant = plant_of(station)
        frame = end_effector_frame(plant, scenario)
        hand = builder.AddNamedSystem("teacher_hand", GuidingHand(plant, frame, **self.hand_gains))
        add_force_sources(builder, station, [hand])
        zero = builder.AddNamedSystem("no_command", ConstantVectorSource(np.zeros(3)))
        builder.Connect(zero.get_output_port(), station.GetInputPort("velocity_command"))
        log = LogVectorOutput(station.GetOutputPort("wam.tip_position"), builder,
                              scenario.control_period)
        diagram = builder.Build()
        rng = np.random.default_rng(self.seed)
        demos, self.references_, self.via_points_, self.via_times_ = [], [], [], []
        for _ in range(n_demos):
            times, points = self.sample_path(rng)
            simulator = Simulator(diagram)
            context = simulator.get_mutable_context()
            start = frame.CalcPoseInWorld(plant.GetMyContextFromRoot(context)).translation()
            reference = Reference(np.r_[0.0, times], np.vstack([start, points]))
            if hold is not None:
                reference = HeldReference(reference, hold)
            hand.set_reference(hand.GetMyMutableContextFromRoot(context), reference)
            simulator.Initialize()
            simulator.AdvanceTo(reference.end_time + self.path.rest)
            recorded = log.FindLog(context)
            demos.append(recorded.data().T.copy())
            self.references_.append(reference.positions(recorded.sample_times()))
            self.via_points_.append(points)
            self.via_times_.append(times)
            if progress is not None:
                progress()
        return Demonstrations(demos, scenario.control_period)
