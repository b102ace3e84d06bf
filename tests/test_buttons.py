"""The melody task's push buttons: model, press dynamics, ButtonMonitor and the WAV output."""

import re
from pathlib import Path

import numpy as np
import pytest
from pydrake.geometry import Role
from pydrake.multibody.parsing import LoadModelDirectives, ProcessModelDirectives
from pydrake.multibody.plant import (AddMultibodyPlantSceneGraph, ExternallyAppliedSpatialForce,
                                     MultibodyPlant)
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.tree import ForceElementIndex, PrismaticJoint, PrismaticSpring
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from scipy.io import wavfile

from hsmm_drake import models
from hsmm_drake.audio import DEFAULT_BUTTON_TONES, write_melody_wav
from hsmm_drake.systems.button_monitor import (BUTTON_JOINTS, BUTTON_MODELS,
                                               DEFAULT_PRESS_DEPTH, DEFAULT_RELEASE_DEPTH,
                                               ButtonMonitor)

MELODY_URL = f"package://{models.PACKAGE_NAME}/scenes/melody_buttons.dmd.yaml"
BUTTON_DIR = Path(models.models_dir()) / "buttons"
TRAVEL = 0.02
STIFFNESS = 100.0
SPRING_REFERENCE = 0.002943               # carries the cap at q = 0
UPPER_STOP = 0.002
DAMPING = 2.0
CAP_MASS = 0.03
G = 9.81
TABLE_TOP = 0.75


def add_table_and_buttons(plant, scene_graph=None):
    parser = models.make_parser(plant, scene_graph)
    parser.AddModelsFromUrl(models.TABLE_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("table"))
    ProcessModelDirectives(LoadModelDirectives(models.resolve_url(MELODY_URL)), plant, parser)


def static_depth(force):
    """Cap displacement under a steady downward force (N), ignoring the lower stop."""
    return SPRING_REFERENCE - (force + CAP_MASS * G) / STIFFNESS


@pytest.fixture(scope="module")
def scene():
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.002)
    add_table_and_buttons(plant, scene_graph)
    plant.Finalize()
    diagram = builder.Build()
    return diagram, plant, scene_graph


def test_the_three_button_files_differ_only_in_colour():
    texts = {}
    for colour in ("white", "red", "blue"):
        text = (BUTTON_DIR / f"button_{colour}.sdf").read_text()
        text = re.sub(r"<!--.*?-->", "", text, flags=re.S)
        text = text.replace(f'"button_{colour}"', '"button_COLOUR"')
        texts[colour] = re.sub(r"<diffuse>[^<]*</diffuse>", "<diffuse>RGBA</diffuse>", text)
    assert texts["white"] == texts["red"] == texts["blue"]


def test_buttons_parse_unactuated_with_spring_and_limits(scene):
    _, plant, _ = scene
    assert plant.num_actuators() == 0
    assert plant.num_positions() == plant.num_velocities() == 3
    for name in BUTTON_MODELS:
        instance = plant.GetModelInstanceByName(name)
        joints = [plant.get_joint(j) for j in plant.GetJointIndices(instance)
                  if plant.get_joint(j).num_positions() == 1]
        assert len(joints) == 1 and isinstance(joints[0], PrismaticJoint)
        joint = joints[0]
        assert joint.name() == "press"
        np.testing.assert_allclose(joint.translation_axis(), [0, 0, 1])
        np.testing.assert_allclose(joint.position_lower_limits(), [-TRAVEL])
        np.testing.assert_allclose(joint.position_upper_limits(), [UPPER_STOP])
        assert joint.default_damping() == pytest.approx(DAMPING)
    n_elements = plant.num_force_elements()
    elements = map(plant.get_force_element, map(ForceElementIndex, range(n_elements)))
    springs = [s for s in elements if isinstance(s, PrismaticSpring)]
    assert sorted(plant.GetModelInstanceName(s.joint().model_instance()) for s in springs) == \
        sorted(BUTTON_MODELS)
    for spring in springs:
        assert spring.stiffness() == pytest.approx(STIFFNESS)
        assert spring.nominal_position() == pytest.approx(SPRING_REFERENCE)
    cap = plant.GetBodyByName("cap", plant.GetModelInstanceByName("button_red"))
    assert cap.default_mass() == pytest.approx(CAP_MASS)


def test_buttons_stand_on_the_table_with_distinct_cap_colours(scene):
    _, plant, scene_graph = scene
    context = plant.CreateDefaultContext()
    tops = {}
    for name in BUTTON_MODELS:
        instance = plant.GetModelInstanceByName(name)
        tops[name] = plant.CalcPointsPositions(context, plant.GetFrameByName("cap_top", instance),
                                               np.zeros(3), plant.world_frame()).ravel()
        housing = plant.GetFrameByName("housing", instance).CalcPoseInWorld(context).translation()
        assert housing[2] == pytest.approx(TABLE_TOP)
        assert tops[name][2] == pytest.approx(TABLE_TOP + 0.08)
        assert 0.0 <= tops[name][0] <= 0.25 and -0.3 <= tops[name][1] <= 0.3
    points = list(tops.values())
    for i in range(3):
        for j in range(i + 1, 3):
            assert np.linalg.norm(points[i] - points[j]) >= 0.2

    inspector = scene_graph.model_inspector()
    colours = {}
    for name in BUTTON_MODELS:
        cap = plant.GetBodyByName("cap", plant.GetModelInstanceByName(name))
        frame_id = plant.GetBodyFrameIdOrThrow(cap.index())
        ids = inspector.GetGeometries(frame_id, Role.kIllustration)
        cap_ids = [g for g in ids if inspector.GetName(g).endswith("cap")]
        assert len(cap_ids) == 1
        rgba = inspector.GetIllustrationProperties(cap_ids[0]).GetProperty("phong", "diffuse")
        colours[name] = (rgba.r(), rgba.g(), rgba.b())
        assert len(inspector.GetGeometries(frame_id, Role.kProximity)) == 1
    assert colours["button_white"][0] > 0.9 and min(colours["button_white"]) > 0.9
    assert colours["button_red"][0] > 0.8 and max(colours["button_red"][1:]) < 0.2
    assert colours["button_blue"][2] > 0.8 and max(colours["button_blue"][:2]) < 0.3


def cap_force(plant, model, force):
    cap = plant.GetBodyByName("cap", plant.GetModelInstanceByName(model))
    applied = ExternallyAppliedSpatialForce()
    applied.body_index = cap.index()
    applied.p_BoBq_B = np.zeros(3)
    applied.F_Bq_W = SpatialForce(np.zeros(3), np.array([0.0, 0.0, -force]))
    return [applied]


def test_ten_newtons_press_a_cap_and_it_returns_when_released():
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=0.002)
    add_table_and_buttons(plant)
    plant.Finalize()
    assert plant.get_discrete_contact_approximation().name == "kLagged"
    monitor = builder.AddSystem(ButtonMonitor(plant, BUTTON_JOINTS))
    builder.Connect(plant.get_state_output_port(), monitor.get_state_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(root)
    force_port = plant.get_applied_spatial_force_input_port()
    joint = plant.GetJointByName("press", plant.GetModelInstanceByName("button_red"))

    force_port.FixValue(plant_context, cap_force(plant, "button_red", 0.0))
    simulator.AdvanceTo(0.3)
    assert abs(joint.get_translation(plant_context)) < 1e-4  # floats on its spring at q = 0
    force_port.FixValue(plant_context, cap_force(plant, "button_red", 2.0))
    simulator.AdvanceTo(0.8)
    depth = joint.get_translation(plant_context)
    assert depth < -DEFAULT_PRESS_DEPTH
    assert depth == pytest.approx(static_depth(2.0), abs=5e-4)
    np.testing.assert_array_equal(monitor.pressed(root), [0, 1, 0])
    force_port.FixValue(plant_context, cap_force(plant, "button_red", 0.0))
    simulator.AdvanceTo(1.3)
    assert joint.get_translation(plant_context) > -DEFAULT_RELEASE_DEPTH
    assert abs(joint.get_translation(plant_context)) < 1e-4
    np.testing.assert_array_equal(monitor.pressed(root), [0, 0, 0])

    (t_press, name), = monitor.press_events(root)
    (t_release, name_released), = monitor.releases(root)
    assert name == name_released == "button_red"
    assert 0.3 < t_press < 0.35 and 0.8 < t_release < 0.85
    others = [plant.GetJointByName("press", plant.GetModelInstanceByName(m))
              for m in ("button_white", "button_blue")]
    assert all(abs(j.get_translation(plant_context)) < 1e-4 for j in others)


@pytest.mark.parametrize("force, pressed", [(0.8, False), (1.3, True), (4.0, True)])
def test_press_threshold_is_one_newton(force, pressed):
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=0.002)
    add_table_and_buttons(plant)
    plant.Finalize()
    monitor = builder.AddSystem(ButtonMonitor(plant, BUTTON_JOINTS))
    builder.Connect(plant.get_state_output_port(), monitor.get_state_input_port())
    simulator = Simulator(builder.Build())
    root = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(root)
    plant.get_applied_spatial_force_input_port().FixValue(
        plant_context, cap_force(plant, "button_blue", force))
    simulator.AdvanceTo(0.5)
    depth = plant.GetJointByName("press", plant.GetModelInstanceByName("button_blue")) \
        .get_translation(plant_context)
    # Static balance, or the lower stop once the force exceeds 2.0 N.
    assert depth == pytest.approx(max(static_depth(force), -TRAVEL), abs=5e-4)
    assert [name for _, name in monitor.press_events(root)] == (["button_blue"] if pressed else [])


# --- ButtonMonitor against a hand-made displacement history -------------------------------

PERIOD = 0.01
DEBOUNCE = 0.03


@pytest.fixture(scope="module")
def bare_plant():
    plant = MultibodyPlant(0.002)
    add_table_and_buttons(plant)
    plant.Finalize()
    return plant


def history():
    """Displacements (n_samples, 3) at t = k * PERIOD, and the expected events."""
    n = 100
    q = np.zeros((n, 3))
    white, red, blue = q[:, 0], q[:, 1], q[:, 2]
    white[10] = -0.015                 # one-sample glitch: ignored
    white[20:50] = -0.015              # press at 0.20
    white[30:36] = -0.007              # inside the hysteresis band: stays pressed
    white[40] = 0.0                    # one-sample release glitch: ignored
    white[50:] = -0.002                # release at 0.50
    red[55:57] = -0.02                 # two samples (0.02 s < debounce): ignored
    red[60:80] = -0.012                # press at 0.60
    red[80:] = -0.006                  # in the band: still pressed at the end
    blue[60:63] = -0.011               # three samples span 0.02 s < debounce: ignored
    blue[70:90] = -0.008               # never deeper than press_depth: no press
    blue[90:] = -0.02                  # press at 0.90 (confirmed at 0.93)
    presses = [(0.20, "button_white"), (0.60, "button_red"), (0.90, "button_blue")]
    releases = [(0.50, "button_white")]
    return q, presses, releases


def run_monitor(monitor, plant, q):
    simulator = Simulator(monitor)
    context = simulator.get_mutable_context()
    port = monitor.get_state_input_port()
    state = np.zeros(plant.num_multibody_states())
    pressed = []
    for k, qk in enumerate(q):
        state[monitor.position_indices] = qk
        port.FixValue(context, state)
        simulator.AdvanceTo((k + 0.5) * PERIOD)  # runs the update at k * PERIOD only
        pressed.append(monitor.get_pressed_output_port().Eval(context).copy())
    return context, np.array(pressed)


def test_monitor_hysteresis_and_debounce_on_a_known_history(bare_plant):
    monitor = ButtonMonitor(bare_plant, BUTTON_JOINTS, press_depth=0.010, release_depth=0.005,
                            debounce=DEBOUNCE, period=PERIOD)
    q, presses, releases = history()
    context, pressed = run_monitor(monitor, bare_plant, q)
    got = monitor.press_events(context)
    assert [name for _, name in got] == [name for _, name in presses]
    np.testing.assert_allclose([t for t, _ in got], [t for t, _ in presses], atol=1e-9)
    got = monitor.releases(context)
    assert [name for _, name in got] == [name for _, name in releases]
    np.testing.assert_allclose([t for t, _ in got], [t for t, _ in releases], atol=1e-9)
    times = monitor.press_times(context)
    assert list(times) == list(BUTTON_MODELS)
    np.testing.assert_allclose(times["button_red"], [0.60], atol=1e-9)

    # The flags switch when the debounce confirms the change (onset + 0.03 s).
    white = pressed[:, 0]
    assert white[:23].max() == 0 and white[23:53].min() == 1 and white[53:].max() == 0
    red = pressed[:, 1]
    assert red[:63].max() == 0 and red[63:].min() == 1
    blue = pressed[:, 2]
    assert blue[:93].max() == 0 and blue[93:].min() == 1
    np.testing.assert_array_equal(monitor.pressed(context), [0, 1, 1])


def test_monitor_without_debounce_reacts_to_every_crossing(bare_plant):
    monitor = ButtonMonitor(bare_plant, BUTTON_JOINTS, debounce=0.0, period=PERIOD)
    q, _, _ = history()
    context, _ = run_monitor(monitor, bare_plant, q)
    white_presses = [t for t, name in monitor.press_events(context) if name == "button_white"]
    np.testing.assert_allclose(white_presses, [0.10, 0.20, 0.41], atol=1e-9)
    white_releases = [t for t, name in monitor.releases(context) if name == "button_white"]
    np.testing.assert_allclose(white_releases, [0.11, 0.40, 0.50], atol=1e-9)


def test_monitor_ports_and_validation(bare_plant):
    monitor = ButtonMonitor(bare_plant)
    assert monitor.get_state_input_port().size() == bare_plant.num_multibody_states()
    assert monitor.get_pressed_output_port().size() == 3
    assert not monitor.HasDirectFeedthrough(monitor.get_state_input_port().get_index(),
                                            monitor.get_pressed_output_port().get_index())
    assert monitor.button_names == BUTTON_MODELS
    context = monitor.CreateDefaultContext()
    assert monitor.press_events(context) == [] and monitor.releases(context) == []

    with pytest.raises(ValueError, match="prismatic joints are: button_white::press, "
                                         "button_red::press, button_blue::press"):
        ButtonMonitor(bare_plant, ["button_green::press", "button_red::press"])
    with pytest.raises(ValueError, match="prismatic joints are: button_white::press"):
        ButtonMonitor(bare_plant, ["button_red::plunger"])
    with pytest.raises(ValueError, match="ambiguous"):
        ButtonMonitor(bare_plant, ["press"])
    with pytest.raises(ValueError, match="release_depth < press_depth"):
        ButtonMonitor(bare_plant, press_depth=0.005, release_depth=0.01)
    with pytest.raises(ValueError, match="release_depth < press_depth"):
        ButtonMonitor(bare_plant, press_depth=0.01, release_depth=0.01)
    with pytest.raises(ValueError, match="never reached"):
        ButtonMonitor(bare_plant, press_depth=0.03, release_depth=0.01)
    with pytest.raises(ValueError, match="debounce"):
        ButtonMonitor(bare_plant, debounce=-0.1)
    with pytest.raises(ValueError, match="button_names"):
        ButtonMonitor(bare_plant, button_names=["a", "a", "b"])


# --- the buttons in the WAM scene ----------------------------------------------------------

def test_melody_buttons_load_with_the_wam_scene_within_reach():
    wam_scene = Path(models.resolve_url(models.WAM_ON_TABLE_URL))
    if not wam_scene.is_file():
        pytest.skip("the WAM scene directives are not there yet")
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.002)
    parser = models.make_parser(plant, scene_graph)
    ProcessModelDirectives(LoadModelDirectives(str(wam_scene)), plant, parser)
    ProcessModelDirectives(LoadModelDirectives(models.resolve_url(MELODY_URL)), plant, parser)
    plant.Finalize()
    diagram = builder.Build()
    wam = plant.GetModelInstanceByName("wam")
    assert plant.num_actuators() == plant.num_actuated_dofs(wam) == 7  # buttons add none
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    base = plant.GetFrameByName("base_link", wam).CalcPoseInWorld(plant_context).translation()
    np.testing.assert_allclose(base, [-0.5, 0.0, 0.75], atol=1e-12)
    shoulder = base + [0.0, 0.0, 0.346]
    for name in BUTTON_MODELS:
        top = plant.GetFrameByName("cap_top", plant.GetModelInstanceByName(name)) \
            .CalcPoseInWorld(plant_context).translation()
        assert np.linalg.norm(top - shoulder) < 0.9

    # Nothing of the arm touches a button in the default pose.
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    assert query.ComputePointPairPenetration() == []
    inspector = query.inspector()
    button_bodies = {int(plant.GetBodyByName(b, plant.GetModelInstanceByName(m)).index())
                     for m in BUTTON_MODELS for b in ("housing", "cap")}
    for pair in query.ComputeSignedDistancePairwiseClosestPoints(0.05):
        bodies = {int(plant.GetBodyFromFrameId(inspector.GetFrameId(g)).index())
                  for g in (pair.id_A, pair.id_B)}
        assert not (bodies & button_bodies), "an arm geometry is within 5 cm of a button"


# --- the WAV ---------------------------------------------------------------------------------

def dominant_frequency(samples, sample_rate):
    spectrum = np.abs(np.fft.rfft(samples * np.hanning(samples.size)))
    return np.fft.rfftfreq(samples.size, 1.0 / sample_rate)[np.argmax(spectrum)]


def test_melody_wav_has_one_tone_per_press(tmp_path):
    events = [(0.5, "button_white"), (1.5, "button_red"), (2.5, "button_blue"),
              (3.2, "button_white")]
    path = write_melody_wav(tmp_path / "sub" / "melody.wav", reversed(events), duration=4.0)
    assert path == tmp_path / "sub" / "melody.wav"
    rate, data = wavfile.read(path)
    assert rate == 22050 and data.dtype == np.int16 and data.ndim == 1
    assert data.size == 4 * 22050
    for t, name in events:
        start = int(t * rate)
        window = data[start + 200:start + int(0.25 * rate)].astype(float)
        assert np.abs(window).max() > 8000
        assert dominant_frequency(window, rate) == pytest.approx(DEFAULT_BUTTON_TONES[name],
                                                                 abs=8.0)
        before = data[start - int(0.15 * rate):start]
        assert np.abs(before).max() == 0  # silence between notes (tone_length 0.3 s)
    assert np.abs(data[int(3.6 * rate):]).max() == 0

    default = write_melody_wav(tmp_path / "default.wav", events[:2], sample_rate=8000)
    rate, data = wavfile.read(default)
    assert rate == 8000 and data.size == int(round((1.5 + 0.3) * 8000))


def test_melody_wav_rejects_unknown_buttons(tmp_path):
    with pytest.raises(ValueError, match="button_green"):
        write_melody_wav(tmp_path / "x.wav", [(0.1, "button_green")])
    with pytest.raises(ValueError, match="press time"):
        write_melody_wav(tmp_path / "x.wav", [(-0.1, "button_red")])
    path = write_melody_wav(tmp_path / "custom.wav", [(0.0, "do"), (0.4, "re")],
                            button_tones={"do": 440.0, "re": 880.0})
    rate, data = wavfile.read(path)
    assert dominant_frequency(data[500:6000].astype(float), rate) == pytest.approx(440, abs=8)
    second = int(0.4 * rate)
    assert dominant_frequency(data[second + 500:second + 6000].astype(float), rate) == \
        pytest.approx(880, abs=8)


def test_monitor_log_overflow_is_reported_not_hidden(bare_plant):
    monitor = ButtonMonitor(bare_plant, BUTTON_JOINTS, debounce=0.0, period=PERIOD, max_events=2)
    q, _, _ = history()
    context, _ = run_monitor(monitor, bare_plant, q)
    with pytest.raises(ValueError, match="max_events=2"):
        monitor.press_events(context)
    with pytest.raises(ValueError, match="max_events"):
        ButtonMonitor(bare_plant, max_events=0)
