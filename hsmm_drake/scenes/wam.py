"""The WAM scene: a scenario described by data, and one builder that turns it into a diagram.

    plant state ──▶ CartesianCompliantController ──torque──▶ plant (WAM on its table)
                      │ measured_position                      ▲ applied spatial forces
                      ▼                                        │
        velocity field  or  HsmmWeighter ─weights─▶ LinearSystemBank
                      │ velocity_command                       │
                      └──────────▶ controller          PerturbationForceSource / teacher hand

The velocity command comes from either a single "velocity field" system (input ``position``,
output ``velocity_command``) or from a weighter (input ``position``, output ``weights``) plus a
bank (inputs ``position`` and ``weights``, output ``velocity_command``). Without either, the
command is zero. With a teacher ``hand``, the controller is switched to gravity compensation
only and the hand's forces guide the arm (kinesthetic teaching).

A scenario YAML looks like::

    control_period: 0.002
    initial_positions: [0, 0.6, 0, 1.6, 0, 0.9, 0]
    perturbations:
    - {kind: hold, start: 1.0, duration: 1.1}
    - {kind: push, start: 3.0, duration: 0.5, direction: [0, 1, 0], magnitude: 30}
"""

from dataclasses import dataclass, field
from typing import Callable, Union

import numpy as np
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_load_typed
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import (AddWeld, FlattenModelDirectives, LoadModelDirectives,
                                       ModelDirective, ModelDirectives, PackageMap,
                                       ProcessModelDirectives)
from pydrake.multibody.plant import (AddMultibodyPlant, ExternallyAppliedSpatialForceMultiplexer,
                                     MultibodyPlant, MultibodyPlantConfig)
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, System
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, VectorLogSink

from hsmm_drake.models import (WAM_ON_TABLE_URL, add_package, find_frame, make_parser,
                               resolve_url)
from hsmm_drake.systems.controller import CartesianCompliantController, CompliantControllerConfig
from hsmm_drake.systems.perturbation import (PerturbationConfig, PerturbationForceSource,
                                             validate_perturbations)

SystemOrFactory = Union[System, Callable[[], System]]


@dataclass
class WamScenario:
    """Everything that defines a WAM run, as data (load with :func:`load_wam_scenario`)."""

    plant_config: MultibodyPlantConfig = field(
        default_factory=lambda: MultibodyPlantConfig(time_step=0.002))
    model_file: str = WAM_ON_TABLE_URL
    """Directives file (package:// URL or path) placing the WAM, its tool and the table."""
    directives: list[ModelDirective] = field(default_factory=list)
    """Further directives (objects of the task), processed after ``model_file``."""
    arm_model: str = "wam"
    """The actuated arm's model instance."""
    arm_attached_models: list[str] = field(default_factory=lambda: ["pusher"])
    """Model instances welded to the arm (tools); they enter the controller's plant too."""
    end_effector_frame: str = "pusher::tip"
    """Scoped name of the controlled, measured and perturbed point."""
    initial_positions: list[float] = field(default_factory=list)
    """Arm joint positions at t = 0; empty: the defaults of the directives."""
    control_period: float = 0.002
    controller: CompliantControllerConfig = field(default_factory=CompliantControllerConfig)
    perturbations: list[PerturbationConfig] = field(default_factory=list)
    visualization_period: float = 1.0 / 32.0
    """Meshcat publish (and recording frame) period, when a Meshcat is given."""


def load_wam_scenario(filename: str | None = None, *, data: str | None = None,
                      defaults: WamScenario | None = None) -> WamScenario:
    """Reads a :class:`WamScenario` from a YAML file (path or package:// URL) or string;
    missing keys keep their defaults."""
    if (filename is None) == (data is None):
        raise ValueError("give exactly one of filename or data")
    return yaml_load_typed(schema=WamScenario,
                           filename=None if filename is None else resolve_url(filename),
                           data=data, defaults=defaults or WamScenario())


@dataclass
class WamDiagram:
    """A built WAM diagram and handles to its parts."""

    diagram: Diagram
    plant: MultibodyPlant
    scene_graph: SceneGraph
    controller_plant: MultibodyPlant
    controller: CartesianCompliantController
    position_log: VectorLogSink
    """End-effector positions (3 x N) at the control rate, from the controller's measurement."""
    scenario: WamScenario
    perturbation: PerturbationForceSource | None = None
    velocity_source: System | None = None
    weighter: System | None = None
    hand: System | None = None
    torque_log: VectorLogSink | None = None
    state_log: VectorLogSink | None = None
    force_log: VectorLogSink | None = None
    visualizer: MeshcatVisualizer | None = None
    meshcat: Meshcat | None = None
    weights_log: VectorLogSink | None = None
    monitors: dict = field(default_factory=dict)
    force_sources: list = field(default_factory=list)
    """The systems of ``extra_force_sources``."""

    def simulate(self, duration: float, simulator: Simulator | None = None) -> Simulator:
        """Runs from t = 0 (or continues ``simulator``) for ``duration`` seconds; records the
        Meshcat animation when a visualizer is present."""
        if simulator is None:
            simulator = Simulator(self.diagram)
            simulator.Initialize()
        if self.visualizer is not None:
            self.visualizer.StartRecording()
        simulator.AdvanceTo(simulator.get_context().get_time() + duration)
        if self.visualizer is not None:
            self.visualizer.StopRecording()
            self.visualizer.PublishRecording()
        return simulator

    def end_effector_positions(self, simulator: Simulator) -> np.ndarray:
        """The logged end-effector positions as an (N, 3) array."""
        return self.position_log.FindLog(simulator.get_context()).data().T.copy()


def scene_directives(scenario: WamScenario) -> list[ModelDirective]:
    """The scenario's directives (model file first), flattened."""
    directives = []
    if scenario.model_file:
        try:
            directives += LoadModelDirectives(resolve_url(scenario.model_file)).directives
        except RuntimeError as err:
            raise ValueError(f"cannot load model_file {scenario.model_file!r}: {err}") from None
    directives += list(scenario.directives)
    package_map = add_package(PackageMap())
    return FlattenModelDirectives(ModelDirectives(directives=directives), package_map).directives


def _model_of(scoped_name: str) -> str:
    return scoped_name.split("::")[0] if "::" in scoped_name else ""


def arm_directives(directives: list[ModelDirective], arm_models: list[str],
                   scene_plant: MultibodyPlant) -> list[ModelDirective]:
    """The directives that build only the arm (and its tools), for the controller's plant.

    A weld of an arm model to something outside the arm (a table frame) becomes a weld to
    world at the same pose, read from the finalized ``scene_plant``.
    """
    keep, context = [], None
    for d in directives:
        if d.add_model is not None and d.add_model.name in arm_models:
            keep.append(d)
        elif d.add_weld is not None and _model_of(d.add_weld.child) in arm_models:
            weld = d.add_weld
            if _model_of(weld.parent) in arm_models:
                keep.append(d)
                continue
            parent = find_frame(scene_plant, weld.parent)
            if not scene_plant.IsAnchored(parent.body()):
                raise ValueError(f"the arm is welded to {weld.parent!r}, which is not fixed")
            context = context or scene_plant.CreateDefaultContext()
            X_PC = weld.X_PC.GetDeterministicValue() if weld.X_PC else RigidTransform()
            X_WC = parent.CalcPoseInWorld(context) @ X_PC
            keep.append(ModelDirective(add_weld=AddWeld(parent="world", child=weld.child,
                                                        X_PC=Transform(X_WC))))
        elif d.add_frame is not None and _model_of(d.add_frame.name) in arm_models:
            keep.append(d)
    return keep


def _as_system(system_or_factory: SystemOrFactory, what: str, *factory_args) -> System:
    if isinstance(system_or_factory, System):
        system = system_or_factory
    elif callable(system_or_factory):
        system = system_or_factory(*factory_args)
    else:
        system = None
    if not isinstance(system, System):
        raise ValueError(f"{what} must be a Drake System or a factory returning one")
    return system


def _port(system: System, kind: str, name: str, size: int | None, what: str):
    has = system.HasInputPort if kind == "input" else system.HasOutputPort
    if not has(name):
        raise ValueError(f"{what} ({system.get_name()!r}) has no {kind} port {name!r}")
    port = system.GetInputPort(name) if kind == "input" else system.GetOutputPort(name)
    if size is not None and port.size() != size:
        raise ValueError(f"{what} {kind} port {name!r} has size {port.size()}, expected {size}")
    return port


def make_controller_plant(scenario: WamScenario, scene_plant: MultibodyPlant) -> MultibodyPlant:
    """The controller's own copy of the arm: arm + tools only, base welded as in the scene."""
    plant = MultibodyPlant(0.0)
    plant.mutable_gravity_field().set_gravity_vector(scene_plant.gravity_field().gravity_vector())
    models = [scenario.arm_model] + list(scenario.arm_attached_models)
    ProcessModelDirectives(
        ModelDirectives(directives=arm_directives(scene_directives(scenario), models,
                                                  scene_plant)),
        plant, make_parser(plant))
    plant.Finalize()
    return plant


def _check_scenario(scenario: WamScenario) -> None:
    if not scenario.control_period > 0:
        raise ValueError(f"control_period must be positive, got {scenario.control_period}")
    if not scenario.visualization_period > 0:
        raise ValueError("visualization_period must be positive")
    validate_perturbations(scenario.perturbations)


def build_wam_diagram(scenario: WamScenario, *, velocity_field: SystemOrFactory | None = None,
                      weighter: SystemOrFactory | None = None,
                      bank: SystemOrFactory | None = None, hand: SystemOrFactory | None = None,
                      meshcat: Meshcat | None = None, log_details: bool = False,
                      add_monitors: Callable | None = None,
                      extra_force_sources: Callable | None = None,
                      add_to_plant: Callable | None = None) -> WamDiagram:
    """Builds the WAM diagram of ``scenario``.

    Args:
        velocity_field: a system with input ``position`` (3) and output ``velocity_command`` (3).
        weighter, bank: instead of ``velocity_field``: ``HsmmWeighter`` (input ``position``,
            output ``weights``) and ``LinearSystemBank`` (inputs ``position``, ``weights``,
            output ``velocity_command``), wired position -> weighter -> bank -> controller.
        hand: a teacher hand (inputs ``body_poses``, ``body_spatial_velocities``, output
            ``spatial_forces``), or a factory called with the scene plant; the controller
            then only compensates gravity.
        meshcat: adds a ``MeshcatVisualizer`` (illustration role) publishing at
            ``scenario.visualization_period``.
        log_details: also log torques, arm state and the perturbation force.
        add_monitors: ``f(builder, plant) -> dict[str, System]`` that adds task monitors (e.g. a
            ButtonMonitor on the plant's state) before the diagram is built; the dict is kept in
            ``WamDiagram.monitors``. With a weighter, its weights are logged in ``weights_log``.
            It is called after ``extra_force_sources``.
        extra_force_sources: ``f(builder, plant) -> list[System]`` of further spatial-force
            sources (e.g. a grasp coupling the hand to an object), each with output
            ``spatial_forces`` and inputs ``body_poses`` and ``body_spatial_velocities`` or
            ``plant_state`` (the plant's full state); they are added to the builder unless ``f``
            already did, those inputs are wired to the plant, and all sources are merged by an
            ``ExternallyAppliedSpatialForceMultiplexer``.
            They are kept in ``WamDiagram.force_sources``.
        add_to_plant: ``f(plant)`` called after the scene's models are loaded and before the
            plant is finalized, to add what only a plant under construction takes (force
            elements such as a grasp's bushing, constraints).
    The velocity systems may also be given as factories (callables without arguments).
    """
    _check_scenario(scenario)
    if velocity_field is not None and (weighter is not None or bank is not None):
        raise ValueError("give either velocity_field or weighter + bank, not both")
    if (weighter is None) != (bank is None):
        raise ValueError("weighter and bank go together")
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    plant.set_name("plant")
    try:
        ProcessModelDirectives(ModelDirectives(directives=scene_directives(scenario)), plant,
                               make_parser(plant))
    except RuntimeError as err:
        raise ValueError(f"cannot build the scene of {scenario.model_file!r}: {err}") from None
    if add_to_plant is not None:
        add_to_plant(plant)
    plant.Finalize()
    if not plant.HasModelInstanceNamed(scenario.arm_model):
        raise ValueError(f"the scene has no arm model instance {scenario.arm_model!r}")
    arm = plant.GetModelInstanceByName(scenario.arm_model)
    if scenario.initial_positions:
        if len(scenario.initial_positions) != plant.num_positions(arm):
            raise ValueError(f"initial_positions needs {plant.num_positions(arm)} values, got "
                             f"{len(scenario.initial_positions)}")
        plant.SetDefaultPositions(arm, scenario.initial_positions)

    controller_plant = make_controller_plant(scenario, plant)
    if controller_plant.num_positions() != plant.num_positions(arm):
        raise ValueError("the controller's arm plant does not match the scene's arm")
    config = (CompliantControllerConfig.gravity_compensation_only() if hand is not None
              else scenario.controller)
    controller = builder.AddNamedSystem("controller", CartesianCompliantController(
        controller_plant, scenario.end_effector_frame, config, scenario.control_period))
    builder.Connect(plant.get_state_output_port(arm), controller.get_state_input_port())
    builder.Connect(controller.get_torque_output_port(), plant.get_actuation_input_port(arm))
    position = controller.get_measured_position_output_port()

    result = dict(weighter=None, velocity_source=None)
    if weighter is not None:
        w = builder.AddNamedSystem("weighter", _as_system(weighter, "weighter"))
        b = builder.AddNamedSystem("bank", _as_system(bank, "bank"))
        weights = _port(w, "output", "weights", None, "weighter")
        builder.Connect(position, _port(w, "input", "position", 3, "weighter"))
        builder.Connect(weights, _port(b, "input", "weights", weights.size(), "bank"))
        builder.Connect(position, _port(b, "input", "position", 3, "bank"))
        command = _port(b, "output", "velocity_command", 3, "bank")
        result.update(weighter=w, velocity_source=b)
    elif velocity_field is not None:
        f = builder.AddNamedSystem("velocity_field", _as_system(velocity_field, "velocity_field"))
        builder.Connect(position, _port(f, "input", "position", 3, "velocity_field"))
        command = _port(f, "output", "velocity_command", 3, "velocity_field")
        result.update(velocity_source=f)
    else:
        command = builder.AddNamedSystem("zero_command",
                                         ConstantVectorSource(np.zeros(3))).get_output_port()
    builder.Connect(command, controller.get_velocity_command_input_port())

    force_sources = []
    perturbation = None
    if scenario.perturbations:
        perturbation = builder.AddNamedSystem("perturbation", PerturbationForceSource(
            plant, scenario.end_effector_frame, scenario.perturbations, scenario.control_period))
        force_sources.append(perturbation)
    hand_system = None
    if hand is not None:
        hand_system = builder.AddNamedSystem("teacher_hand", _as_system(hand, "hand", plant))
        force_sources.append(hand_system)
    extra = []
    if extra_force_sources is not None:
        extra = list(extra_force_sources(builder, plant) or [])
        present = builder.GetSystems()
        for i, source in enumerate(extra):
            if not isinstance(source, System):
                raise ValueError(f"extra_force_sources returned {source!r}, not a Drake System")
            if not any(source is p for p in present):
                builder.AddSystem(source)
            _port(source, "output", "spatial_forces", None, f"extra force source {i}")
            if not source.HasInputPort("plant_state"):
                for name in ("body_poses", "body_spatial_velocities"):
                    _port(source, "input", name, None, f"extra force source {i}")
        force_sources += extra
    plant_outputs = {"body_poses": plant.get_body_poses_output_port(),
                     "body_spatial_velocities": plant.get_body_spatial_velocities_output_port(),
                     "plant_state": plant.get_state_output_port()}
    for source in force_sources:
        for name, output in plant_outputs.items():
            if source.HasInputPort(name):
                builder.Connect(output, source.GetInputPort(name))
    if len(force_sources) == 1:
        builder.Connect(force_sources[0].GetOutputPort("spatial_forces"),
                        plant.get_applied_spatial_force_input_port())
    elif len(force_sources) > 1:
        mux = builder.AddNamedSystem("force_multiplexer",
                                     ExternallyAppliedSpatialForceMultiplexer(len(force_sources)))
        for i, source in enumerate(force_sources):
            builder.Connect(source.GetOutputPort("spatial_forces"), mux.get_input_port(i))
        builder.Connect(mux.get_output_port(), plant.get_applied_spatial_force_input_port())

    h = scenario.control_period
    position_log = LogVectorOutput(position, builder, h)
    position_log.set_name("end_effector_log")
    logs = {}
    if log_details:
        logs["torque_log"] = LogVectorOutput(controller.get_torque_output_port(), builder, h)
        logs["state_log"] = LogVectorOutput(plant.get_state_output_port(arm), builder, h)
        if perturbation is not None:
            logs["force_log"] = LogVectorOutput(perturbation.get_force_output_port(), builder, h)
    if weighter is not None:
        logs["weights_log"] = LogVectorOutput(result["weighter"].GetOutputPort("weights"), builder, h)
    monitors = add_monitors(builder, plant) if add_monitors is not None else {}
    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat,
            MeshcatVisualizerParams(publish_period=scenario.visualization_period))

    builder.ExportOutput(position, "end_effector_position")
    builder.ExportOutput(plant.get_state_output_port(arm), "arm_state")
    builder.ExportOutput(controller.get_torque_output_port(), "arm_torque")
    diagram = builder.Build()
    diagram.set_name("wam")
    return WamDiagram(diagram=diagram, plant=plant, scene_graph=scene_graph,
                      controller_plant=controller_plant, controller=controller,
                      position_log=position_log, scenario=scenario, perturbation=perturbation,
                      hand=hand_system, visualizer=visualizer, meshcat=meshcat,
                      monitors=monitors, force_sources=extra, **result, **logs)
