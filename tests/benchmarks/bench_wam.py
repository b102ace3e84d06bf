"""Speed of the WAM loop (a script, not collected by pytest).

    PYTHONPATH=. python tests/benchmarks/bench_wam.py [--duration 10] [--repeats 5] [--json PATH]

Cases (2 ms control period, the same straight reach of the pusher tip in every case):
    compliant   plant + CartesianCompliantController + a velocity field (Python), no recording
    idc         the same plant tracking the same joint path (recorded from the compliant run)
                with Drake's C++ InverseDynamicsController
    meshcat     the compliant case with a MeshcatVisualizer recording at 32 fps, plus the size of
                the exported StaticHtml()
Reports the median wall time over the repeats, the real-time factor (simulated / wall) and the
ratio compliant / idc.
"""

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.multibody.parsing import ModelDirectives, ProcessModelDirectives
from pydrake.multibody.plant import AddMultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from hsmm_drake.models import make_parser

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # tests/ for helpers.py
from helpers import PointAttractor  # noqa: E402
from hsmm_drake.scenes.station import (WamScenario, make_controller_plant, make_wam_station,  # noqa: E402
                                       scene_directives, visualizer_of)

START = np.array([0.1242, 0.0, 1.2045])
TARGET = START + np.array([0.10, 0.25, -0.20])




def time_runs(diagram, duration, repeats, before=None, after=None):
    """Median wall time of Simulator.AdvanceTo(duration) (initialization excluded)."""
    walls = []
    for _ in range(repeats):
        simulator = Simulator(diagram)
        simulator.Initialize()
        if before:
            before()
        start = time.perf_counter()
        simulator.AdvanceTo(duration)
        walls.append(time.perf_counter() - start)
        if after:
            after()
    return float(np.median(walls)), walls, simulator


def build_reach(scenario, meshcat=None):
    """The station with a point attractor on its tip; returns (diagram, station, state log, tip log)."""
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", make_wam_station(scenario, meshcat))
    field = builder.AddSystem(PointAttractor(TARGET))
    builder.Connect(station.GetOutputPort("wam.tip_position"), field.get_input_port())
    builder.Connect(field.get_output_port(), station.GetInputPort("velocity_command"))
    state_log = LogVectorOutput(station.GetOutputPort("wam.state"), builder, scenario.control_period)
    tip_log = LogVectorOutput(station.GetOutputPort("wam.tip_position"), builder, scenario.control_period)
    return builder.Build(), station, state_log, tip_log


def recorded_joint_path(scenario, duration):
    diagram, _, state_log, tip_log = build_reach(scenario)
    simulator = Simulator(diagram)
    simulator.Initialize()
    simulator.AdvanceTo(duration)
    log = state_log.FindLog(simulator.get_context())
    return log.sample_times(), log.data(), tip_log.FindLog(simulator.get_context()).data().T


def build_idc_diagram(scenario, times, states):
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(scenario.plant_config, builder)
    ProcessModelDirectives(ModelDirectives(directives=scene_directives(scenario)), plant,
                           make_parser(plant))
    plant.Finalize()
    arm = plant.GetModelInstanceByName(scenario.arm_model)
    robot = make_controller_plant(scenario, plant)
    n = robot.num_positions()
    idc = builder.AddSystem(InverseDynamicsController(
        robot, kp=np.full(n, 100.0), ki=np.zeros(n), kd=np.full(n, 20.0),
        has_reference_acceleration=False))
    path = PiecewisePolynomial.CubicHermite(times, states[:n], states[n:])
    source = builder.AddSystem(TrajectorySource(path, output_derivative_order=1))
    builder.Connect(source.get_output_port(), idc.get_input_port_desired_state())
    builder.Connect(plant.get_state_output_port(arm), idc.get_input_port_estimated_state())
    builder.Connect(idc.get_output_port_control(), plant.get_actuation_input_port(arm))
    log = LogVectorOutput(plant.get_state_output_port(arm), builder, scenario.control_period)
    diagram = builder.Build()
    plant.SetDefaultPositions(arm, states[:n, 0])
    return diagram, log, robot


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", metavar="PATH", help="also write the results as JSON")
    args = parser.parse_args()
    T, repeats = args.duration, args.repeats
    scenario = WamScenario()
    rows = []

    compliant, _, _, _ = build_reach(scenario)
    wall, walls, _ = time_runs(compliant, T, repeats)
    steps = T / scenario.control_period
    rows.append(dict(case="compliant", wall_s=wall, rtf=T / wall, us_per_step=1e6 * wall / steps,
                     walls=walls))

    times, states, ee = recorded_joint_path(scenario, T)
    idc_diagram, idc_log, _robot = build_idc_diagram(scenario, times, states)
    wall, walls, simulator = time_runs(idc_diagram, T, repeats)
    q_idc = idc_log.FindLog(simulator.get_context()).data()
    n = q_idc.shape[0] // 2
    joint_error = float(np.abs(q_idc[:n, :len(times)] - states[:n, :q_idc.shape[1]]).max())
    rows.append(dict(case="idc", wall_s=wall, rtf=T / wall, us_per_step=1e6 * wall / steps,
                     walls=walls, max_joint_tracking_error_rad=joint_error))

    meshcat = Meshcat()
    recorded, station, _, _ = build_reach(scenario, meshcat)
    visualizer = visualizer_of(station)

    def publish():
        visualizer.StopRecording()
        visualizer.PublishRecording()

    wall, walls, _ = time_runs(recorded, T, repeats,
                               before=visualizer.StartRecording, after=publish)
    html_bytes = len(meshcat.StaticHtml().encode())
    rows.append(dict(case="meshcat", wall_s=wall, rtf=T / wall, us_per_step=1e6 * wall / steps,
                     walls=walls, html_mb=html_bytes / 1e6, fps=1 / scenario.visualization_period))

    ratio = rows[0]["wall_s"] / rows[1]["wall_s"]
    print(f"WAM loop, {T:g} s simulated, {scenario.control_period * 1e3:g} ms period, "
          f"median of {repeats} ({platform.node()}, {platform.processor() or platform.machine()})")
    print(f"{'case':<10} {'wall (s)':>9} {'RTF':>7} {'us/step':>8}  notes")
    for row in rows:
        notes = ""
        if row["case"] == "idc":
            notes = f"max joint error vs path {row['max_joint_tracking_error_rad']:.2e} rad"
        if row["case"] == "meshcat":
            notes = f"StaticHtml {row['html_mb']:.2f} MB at {row['fps']:g} fps"
        print(f"{row['case']:<10} {row['wall_s']:9.3f} {row['rtf']:7.1f} "
              f"{row['us_per_step']:8.1f}  {notes}")
    print(f"compliant / idc wall-time ratio: {ratio:.2f}")
    print(f"reach end error {np.linalg.norm(ee[-1] - TARGET) * 1e3:.2f} mm")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(dict(duration_s=T, repeats=repeats, control_period_s=scenario.control_period,
                           cases=rows, compliant_over_idc=ratio), f, indent=2)


if __name__ == "__main__":
    main()
