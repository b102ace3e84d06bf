"""The WAM station: a scenario described by data, and one builder that turns it into a closed
Diagram with named ports, in the manner of RussTedrake/manipulation's ``MakeHardwareStation``::

    velocity_command ─▶┌─────────────────── station ───────────────────┐─▶ wam.state
                       │ CartesianCompliantController ──torque──▶ plant │─▶ wam.tip_position
    applied_spatial_ ─▶│ (gravity compensation, F = m xdd_d)     (WAM,  │─▶ wam.tip_velocity
      force            │                                   task objects)│─▶ wam.torque_commanded
                       │ scene graph ── MeshcatVisualizer (if given)     │─▶ plant_state, body_poses,
                       └────────────────────────────────────────────────┘   body_spatial_velocities,
                                                                            <model>.state (each other
                                                                            model with joints),
                                                                            query_object, contact_results

Everything else is wired outside: the skill's policy (``wam.tip_position`` -> ``velocity_command``),
the perturbations (:func:`add_force_sources`, :func:`make_perturbation_source`), a teacher's
hand, the task monitors (on ``plant_state``) and the loggers. So a user composes::

    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", make_wam_station(scenario, meshcat))
    policy = builder.AddNamedSystem("policy", skill.policy("thsmm", sampled=True))
    builder.Connect(station.GetOutputPort("wam.tip_position"), policy.GetInputPort("position"))
    builder.Connect(policy.GetOutputPort("velocity_command"), station.GetInputPort("velocity_command"))
    add_force_sources(builder, station, [make_perturbation_source(station, scenario)])

A scenario YAML (:func:`load_wam_scenario`) chooses the plant, the scene, the controller's
gains, the perturbations, compliant grasps and the camera::

    control_period: 0.002
    initial_positions: [0, 0.6, 0, 1.6, 0, 0.9, 0]
    controller: {virtual_mass: 2.5, velocity_gain: 30.0}
    perturbations:
    - {kind: hold, start: 1.0, duration: 1.1}
    - {kind: push, start: 3.0, duration: 0.5, direction: [0, 1, 0], magnitude: 30}

The scene directives are loaded and flattened once per station; the end-effector frame is
resolved in one place, :func:`end_effector_frame`.
"""

from dataclasses import dataclass, field, replace
from typing import Iterable, Sequence

import numpy as np
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_load_typed
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import (AddWeld, FlattenModelDirectives, LoadModelDirectives,
                                       ModelDirective, ModelDirectives, PackageMap,
                                       ProcessModelDirectives)
from pydrake.multibody.plant import (AddMultibodyPlant, ExternallyAppliedSpatialForceMultiplexer,
                                     MultibodyPlant, MultibodyPlantConfig)
from pydrake.multibody.tree import (ForceElementIndex, Frame, LinearBushingRollPitchYaw,
                                    ModelInstanceIndex)
from pydrake.systems.framework import Diagram, DiagramBuilder, System

from hsmm_drake.models import WAM_ON_TABLE_URL, add_package, find_frame, make_parser, resolve_url
from hsmm_drake import _validate
from hsmm_drake.station.arms import arm_scene_directives, default_joint_damping, get_arm
from hsmm_drake.systems.controller import (CartesianCompliantController, CompliantControllerConfig,
                                           check_controller_config)
from hsmm_drake.systems.perturbation import (PerturbationConfig, PerturbationForceSource,
                                             validate_perturbations)

PLANT = "plant"
CONTROLLER = "controller"
VISUALIZER = "meshcat_visualizer"
"""Names of the station's subsystems (``station.GetSubsystemByName(PLANT)``)."""


@dataclass
class GraspConfig:
    """A compliant grasp: an isotropic spring-damper between a hand frame and an object frame
    (a Drake ``LinearBushingRollPitchYaw`` added to the plant before it is finalized)."""

    hand: str = "pusher::tip"
    """Scoped name of the gripping frame."""
    object: str = ""
    """Scoped name of the held frame (e.g. ``railway::coupling``)."""
    stiffness: float = 150.0
    """N/m, on all three axes."""
    damping: float = 3.0
    """N s/m."""


@dataclass
class WamScenario:
    """Everything that defines a WAM station and its run, as data (:func:`load_wam_scenario`)."""

    plant_config: MultibodyPlantConfig = field(
        default_factory=lambda: MultibodyPlantConfig(time_step=0.002))
    robot: str = "wam"
    """The arm: ``wam``, ``panda``, ``ur5``, ``xarm7``, another name registered in
    hsmm_drake.station.arms, or an arm YAML file. Any arm but the WAM replaces the WAM's scene: leave
    ``model_file``, ``arm_model`` and ``arm_attached_models`` at their defaults (the station
    loads the table, the arm at ``arm_mount`` and the pusher on its flange)."""
    arm_mount: list[float] = field(default_factory=list)
    """Where the arm's base stands (world, m); empty: the arm's default (the WAM's mount). The
    tasks place it within the arm's reach (hsmm_drake.station.place_arm)."""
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
    """Period (s) of the compliant controller's update (the paper's 2 ms control loop)."""
    controller: CompliantControllerConfig = field(default_factory=CompliantControllerConfig)
    perturbations: list[PerturbationConfig] = field(default_factory=list)
    """Holds and pushes of the end effector; the station does not apply them:
    :func:`make_perturbation_source` turns them into a force source wired outside."""
    grasps: list[GraspConfig] = field(default_factory=list)
    """Compliant grasps between the hand and objects of the scene (the railway's car)."""
    visualization_period: float = 1.0 / 32.0
    """Meshcat publish (and recording frame) period, when a Meshcat is given."""
    camera_position: list[float] = field(default_factory=list)
    """Meshcat camera position (world, m); empty: Meshcat's default view."""
    camera_target: list[float] = field(default_factory=list)
    """The point the camera looks at (world, m)."""


def load_wam_scenario(filename: str | None = None, *, data: str | None = None,
                      defaults: WamScenario | None = None) -> WamScenario:
    """Reads a :class:`WamScenario` from a YAML file (path or package:// URL) or string;
    missing keys keep their defaults."""
    if (filename is None) == (data is None):
        raise ValueError("give exactly one of filename or data")
    for name, value in (("filename", filename), ("data", data)):
        if value is not None and not isinstance(value, str):
            raise TypeError(f"{name} must be a string, got {type(value).__name__}")
    source = "the scenario data" if filename is None else f"scenario file {filename!r}"
    if filename is not None:
        path = resolve_url(filename)
        try:
            with open(path, encoding="utf-8") as f:
                data = f.read()
        except OSError as err:
            raise ValueError(f"cannot read {source}: {err.strerror or err}") from None
        except UnicodeDecodeError:
            raise ValueError(f"{source} is not UTF-8 text") from None
    import yaml

    # Check the YAML itself first: Drake's reader lets PyYAML's parser errors (and its own
    # RuntimeError / AssertionError for schema mismatches) escape with many lines of context.
    try:
        root = yaml.safe_load(data)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise ValueError(f"{source} is not valid YAML: {problem}{where}") from None
    if root is None:
        data = "{}"          # an empty document: every field keeps its default
    elif not isinstance(root, dict):
        raise ValueError(f"{source} must be a mapping of WamScenario fields, got a {type(root).__name__}")
    try:
        return yaml_load_typed(schema=WamScenario, data=data, defaults=defaults or WamScenario())
    except (RuntimeError, AssertionError) as err:
        detail = str(err).splitlines()[0] if str(err) else ""
        if isinstance(err, AssertionError):
            detail = f"a field has a value of the wrong kind ({detail or 'no detail'})"
        raise ValueError(f"{source} does not match the WamScenario fields: {detail}") from None


def check_scenario(scenario: WamScenario) -> None:
    """Raises ValueError naming the first bad field of ``scenario`` that needs no plant."""
    _validate.real("control_period", scenario.control_period, low=0.0, low_open=True, high=1.0)
    _validate.real("visualization_period", scenario.visualization_period, low=0.0, low_open=True)
    _validate.real("plant_config.time_step", scenario.plant_config.time_step, low=0.0)
    if scenario.initial_positions:
        _validate.array("initial_positions", scenario.initial_positions, ndim=1)
    check_controller_config(scenario.controller, None)
    validate_perturbations(scenario.perturbations)
    for i, g in enumerate(scenario.grasps):
        if not g.object:
            raise ValueError(f"grasp {i}: give the held frame (object)")
        if not (np.isfinite(g.stiffness) and g.stiffness > 0 and np.isfinite(g.damping)
                and g.damping >= 0):
            raise ValueError(f"grasp {i}: needs stiffness > 0 and damping >= 0")
    for name in ("camera_position", "camera_target"):
        value = getattr(scenario, name)
        if value and len(value) != 3:
            raise ValueError(f"{name} needs 3 values (x, y, z), got {value}")
    if bool(scenario.camera_position) != bool(scenario.camera_target):
        raise ValueError("give both camera_position and camera_target, or neither")
    if scenario.arm_mount:
        _validate.array("arm_mount", scenario.arm_mount, shape=(3,))
    get_arm(scenario.robot)                    # a clear error for an unknown robot


_WAM_DAMPING = CompliantControllerConfig().joint_damping


def resolve_robot(scenario: WamScenario) -> WamScenario:
    """The scenario with its ``robot`` spelled out: for any arm but the WAM, the arm's scene
    (table, arm at ``arm_mount``, pusher) in place of the WAM's ``model_file`` and the arm's
    model instance as ``arm_model``. Unchanged for the WAM, or when already resolved."""
    if scenario.robot == "wam" and not scenario.arm_mount:
        return scenario
    arm = get_arm(scenario.robot)
    if not scenario.model_file and scenario.arm_model == arm.name:
        return scenario                         # already resolved
    if scenario.model_file != WAM_ON_TABLE_URL or scenario.arm_model != "wam" \
            or list(scenario.arm_attached_models) != ["pusher"]:
        raise ValueError(f"robot {scenario.robot!r} brings its own scene: leave model_file, arm_model and "
                         "arm_attached_models at their defaults (or give robot: wam with your own scene)")
    return replace(scenario, model_file="", arm_model=arm.name,
                   initial_positions=list(scenario.initial_positions or arm.ready_posture),
                   directives=arm_scene_directives(arm, scenario.arm_mount) + list(scenario.directives))


def _arm_controller_config(scenario: WamScenario, controller_plant: MultibodyPlant) -> CompliantControllerConfig:
    """The scenario's controller gains; for an arm other than the WAM whose joint damping was
    left at the WAM's default, the arm's own (:func:`hsmm_drake.station.arms.default_joint_damping`)."""
    config = scenario.controller
    if scenario.robot == "wam" or list(config.joint_damping) != list(_WAM_DAMPING):
        return config
    arm = get_arm(scenario.robot)
    damping = list(arm.joint_damping) or default_joint_damping(controller_plant.GetEffortUpperLimits())
    return replace(config, joint_damping=damping)


def _arm_position_slice(plant: MultibodyPlant, arm) -> np.ndarray:
    """The indices of the arm's positions in the plant's position vector."""
    return np.concatenate([np.arange(plant.get_joint(j).position_start(),
                                     plant.get_joint(j).position_start() + plant.get_joint(j).num_positions())
                           for j in plant.GetJointIndices(arm)]).astype(int)


def scene_directives(scenario: WamScenario) -> list[ModelDirective]:
    """The scenario's directives (model file first), flattened."""
    scenario = resolve_robot(scenario)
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


def make_controller_plant(scenario: WamScenario, scene_plant: MultibodyPlant,
                          directives: list[ModelDirective] | None = None) -> MultibodyPlant:
    """The controller's own copy of the arm: arm + tools only, base welded as in the scene.
    ``directives``: the scene's flattened directives, if already loaded."""
    scenario = resolve_robot(scenario)
    plant = MultibodyPlant(0.0)
    plant.mutable_gravity_field().set_gravity_vector(scene_plant.gravity_field().gravity_vector())
    models = [scenario.arm_model] + list(scenario.arm_attached_models)
    directives = scene_directives(scenario) if directives is None else directives
    ProcessModelDirectives(
        ModelDirectives(directives=arm_directives(directives, models, scene_plant)),
        plant, make_parser(plant))
    plant.Finalize()
    return plant


def end_effector_frame(plant: MultibodyPlant, scenario: WamScenario) -> Frame:
    """The scenario's end-effector frame in ``plant`` (the scene's or the controller's): the
    one place that resolves it, for the controller, the perturbations and a teacher's hand."""
    return find_frame(plant, scenario.end_effector_frame)


def add_scene_models(scenario: WamScenario, plant: MultibodyPlant,
                     directives: list[ModelDirective] | None = None) -> list[ModelDirective]:
    """Loads the scene into an unfinalized ``plant``, adds the grasps, finalizes it and sets the
    arm's initial positions; returns the flattened directives used."""
    scenario = resolve_robot(scenario)
    directives = scene_directives(scenario) if directives is None else directives
    try:
        ProcessModelDirectives(ModelDirectives(directives=directives), plant, make_parser(plant))
    except RuntimeError as err:
        raise ValueError(f"cannot build the scene of {scenario.model_file!r}: {err}") from None
    for grasp in scenario.grasps:
        add_grasp(plant, grasp)
    plant.Finalize()
    if not plant.HasModelInstanceNamed(scenario.arm_model):
        raise ValueError(f"the scene has no arm model instance {scenario.arm_model!r}")
    arm = plant.GetModelInstanceByName(scenario.arm_model)
    if scenario.initial_positions:
        if len(scenario.initial_positions) != plant.num_positions(arm):
            raise ValueError(f"initial_positions needs {plant.num_positions(arm)} values, got "
                             f"{len(scenario.initial_positions)}")
        q = np.asarray(scenario.initial_positions, dtype=float)
        low = plant.GetPositionLowerLimits()[_arm_position_slice(plant, arm)]
        high = plant.GetPositionUpperLimits()[_arm_position_slice(plant, arm)]
        outside = np.flatnonzero((q < low) | (q > high))
        if outside.size:
            i = int(outside[0])
            raise ValueError(f"initial_positions[{i}] = {q[i]:g} rad is outside joint {i + 1}'s limits "
                             f"[{low[i]:g}, {high[i]:g}]")
        plant.SetDefaultPositions(arm, q)
    return directives


def add_grasp(plant: MultibodyPlant, grasp: GraspConfig) -> LinearBushingRollPitchYaw:
    """Adds ``grasp`` to an unfinalized plant (a force-only bushing, no torque terms)."""
    from hsmm_drake.systems.track_monitor import add_grasp as add_bushing

    return add_bushing(plant, hand=grasp.hand, car=grasp.object, stiffness=grasp.stiffness,
                       damping=grasp.damping)


def make_wam_station(scenario: WamScenario, meshcat: Meshcat | None = None) -> Diagram:
    """The closed station Diagram of ``scenario`` (module docstring for its ports).

    Subsystems: ``plant`` (the scene's MultibodyPlant), ``scene_graph``, ``controller`` (a
    :class:`CartesianCompliantController` on its own arm-only plant, running every
    ``control_period``) and, with ``meshcat``, ``meshcat_visualizer`` publishing every
    ``visualization_period`` (record with :func:`visualizer_of`). The inputs
    ``velocity_command`` and ``applied_spatial_force`` are left for the user to connect; the
    controller needs the former (connect a zero source to let the arm hold its pose).
    """
    check_scenario(scenario)
    scenario = resolve_robot(scenario)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    plant.set_name(PLANT)
    directives = add_scene_models(scenario, plant)
    arm = plant.GetModelInstanceByName(scenario.arm_model)
    controller_plant = make_controller_plant(scenario, plant, directives)
    if controller_plant.num_positions() != plant.num_positions(arm):
        raise ValueError("the controller's arm plant does not match the scene's arm")
    end_effector_frame(plant, scenario)          # a clear error if the scene lacks it
    controller = builder.AddNamedSystem(CONTROLLER, CartesianCompliantController(
        controller_plant, end_effector_frame(controller_plant, scenario),
        _arm_controller_config(scenario, controller_plant), scenario.control_period))
    builder.Connect(plant.get_state_output_port(arm), controller.get_state_input_port())
    builder.Connect(controller.get_torque_output_port(), plant.get_actuation_input_port(arm))
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat,
            MeshcatVisualizerParams(publish_period=scenario.visualization_period))
        visualizer.set_name(VISUALIZER)
        if scenario.camera_position:
            meshcat.SetCameraPose(np.asarray(scenario.camera_position, float),
                                  np.asarray(scenario.camera_target, float))

    builder.ExportInput(controller.get_velocity_command_input_port(), "velocity_command")
    builder.ExportInput(plant.get_applied_spatial_force_input_port(), "applied_spatial_force")
    builder.ExportOutput(plant.get_state_output_port(arm), "wam.state")
    builder.ExportOutput(controller.get_measured_position_output_port(), "wam.tip_position")
    builder.ExportOutput(controller.get_measured_velocity_output_port(), "wam.tip_velocity")
    builder.ExportOutput(controller.get_torque_output_port(), "wam.torque_commanded")
    for i in range(plant.num_model_instances()):
        model = ModelInstanceIndex(i)
        if model != arm and plant.num_multibody_states(model) > 0:
            builder.ExportOutput(plant.get_state_output_port(model),
                                 f"{plant.GetModelInstanceName(model)}.state")
    builder.ExportOutput(plant.get_state_output_port(), "plant_state")
    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(plant.get_body_spatial_velocities_output_port(), "body_spatial_velocities")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    station = builder.Build()
    station.set_name("station")
    return station


# ---- handles into a station --------------------------------------------------------------------

def plant_of(station: Diagram) -> MultibodyPlant:
    """The station's scene plant."""
    return station.GetSubsystemByName(PLANT)


def controller_of(station: Diagram) -> CartesianCompliantController:
    return station.GetSubsystemByName(CONTROLLER)


def visualizer_of(station: Diagram) -> MeshcatVisualizer | None:
    """The station's MeshcatVisualizer, or None when it was built without a Meshcat."""
    return station.GetSubsystemByName(VISUALIZER) if station.HasSubsystemNamed(VISUALIZER) else None


def grasps_of(station_or_plant) -> list[LinearBushingRollPitchYaw]:
    """The grasps (bushings) of the scene plant, in the order of ``scenario.grasps``."""
    plant = station_or_plant if isinstance(station_or_plant, MultibodyPlant) else plant_of(station_or_plant)
    elements = [plant.get_force_element(ForceElementIndex(i)) for i in range(plant.num_force_elements())]
    return [e for e in elements if isinstance(e, LinearBushingRollPitchYaw)]


# ---- what is wired outside -----------------------------------------------------------------------

def make_perturbation_source(station: Diagram, scenario: WamScenario,
                             perturbations: Sequence[PerturbationConfig] | None = None
                             ) -> PerturbationForceSource | None:
    """A force source applying ``perturbations`` (default: the scenario's) to the end effector,
    updated every control period; None when there are none. Wire it with
    :func:`add_force_sources`."""
    perturbations = scenario.perturbations if perturbations is None else list(perturbations)
    if not perturbations:
        return None
    plant = plant_of(station)
    source = PerturbationForceSource(plant, end_effector_frame(plant, scenario), perturbations,
                                     scenario.control_period)
    source.set_name("perturbation")
    return source


_PLANT_OUTPUTS = ("body_poses", "body_spatial_velocities", "plant_state")


def add_force_sources(builder: DiagramBuilder, station: System,
                      sources: Iterable[System | None]) -> list[System]:
    """Adds spatial-force sources (output ``spatial_forces``; inputs among ``body_poses``,
    ``body_spatial_velocities``, ``plant_state``, wired to the station's outputs of the same
    names) and merges them into the station's ``applied_spatial_force``. ``None`` entries are
    skipped; sources not yet in ``builder`` are added. Returns the sources wired."""
    sources = [s for s in sources if s is not None]
    present = builder.GetSystems()
    for i, source in enumerate(sources):
        if not isinstance(source, System):
            raise ValueError(f"force source {i} is {source!r}, not a Drake System")
        if not source.HasOutputPort("spatial_forces"):
            raise ValueError(f"force source {i} ({source.get_name()!r}) has no output port "
                             "'spatial_forces'")
        if not any(source is p for p in present):
            builder.AddSystem(source)
        for name in _PLANT_OUTPUTS:
            if source.HasInputPort(name):
                builder.Connect(station.GetOutputPort(name), source.GetInputPort(name))
    target = station.GetInputPort("applied_spatial_force")
    if len(sources) == 1:
        builder.Connect(sources[0].GetOutputPort("spatial_forces"), target)
    elif len(sources) > 1:
        mux = builder.AddNamedSystem("force_multiplexer",
                                     ExternallyAppliedSpatialForceMultiplexer(len(sources)))
        for i, source in enumerate(sources):
            builder.Connect(source.GetOutputPort("spatial_forces"), mux.get_input_port(i))
        builder.Connect(mux.get_output_port(), target)
    return sources
