"""The live session without a browser: the control panel read from Meshcat (clicks and slider
values set from Python), the switchable weighter against the filters it runs, the hand and the
point, the task clock, whole sessions driven by scripted clicks, and the command line.

A click is what the page sends when a person clicks: a websocket message, injected here with
``Meshcat._InjectWebsocketMessage`` (Drake's own hook for this) in the thread that made the
Meshcat.
"""

import gc
import warnings

import numpy as np
import pytest
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from hsmm_drake import Skill
from hsmm_drake.cli import main
from hsmm_drake.live import controls
from hsmm_drake.live.controls import ControlPanel, weighting_button
from hsmm_drake.live.session import LiveSession, build_live, make_selector, reference_path
from hsmm_drake.live.systems import KnobFilters, LiveHand, LivePoint, SwitchableWeighter, TaskClock
from hsmm_drake.mechanism import WeightingChoice
from hsmm_drake.systems.weighter import HsmmWeighter
from injected import click, slide


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat()


def _arcs(n=3, T=100, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, T)[:, None]
    return [np.hstack([30 * np.cos(np.pi * t), 30 * np.sin(np.pi * t)]) + rng.normal(scale=0.5, size=2)
            for _ in range(n)]


@pytest.fixture(scope="module")
def planar_skill():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return Skill.fit(_arcs(), 0.02, 4, stability="via_points", order=1)


# ---- the control panel ----------------------------------------------------------------------------

LABELS = ["GMM", "tHSMM", "knob"]


def _panel(meshcat, dims=3, **kw):
    panel = ControlPanel(meshcat, LABELS, knob_index=2, initial=1, dims=dims, **kw)
    simulator = Simulator(panel)
    simulator.Initialize()
    return panel, simulator


def _read(panel, simulator, periods=1):
    simulator.AdvanceTo(simulator.get_context().get_time() + periods * panel.period + 1e-9)
    ctx = simulator.get_context()
    return {name: panel.GetOutputPort(name).Eval(ctx) for name in ("hold", "push_force", "selection", "requests")}


def test_the_panel_puts_its_controls_on_the_page(meshcat):
    panel, _ = _panel(meshcat)
    assert set(panel.button_names) <= set(meshcat.GetButtonNames())
    assert {"Hold", "Push", "Reset", "Stop", "weighting: GMM", "weighting: tHSMM", "weighting: knob"} <= \
        set(meshcat.GetButtonNames())
    assert {controls.FORCE, controls.AZIMUTH, controls.ELEVATION, controls.KNOB} <= set(meshcat.GetSliderNames())
    for port in ("hold", "push_force", "selection", "requests"):
        assert panel.GetOutputPort(port).size() in (1, 2, 3)
    assert panel.num_input_ports() == 0
    panel.remove_controls()
    assert "Hold" not in meshcat.GetButtonNames() and controls.KNOB not in meshcat.GetSliderNames()
    planar = ControlPanel(meshcat, LABELS, knob_index=None, dims=2)      # no elevation, no knob in 2-D
    assert controls.ELEVATION not in meshcat.GetSliderNames() and controls.KNOB not in meshcat.GetSliderNames()
    assert planar.GetOutputPort("push_force").size() == 2


def test_hold_toggles_on_each_click_and_a_double_click_between_reads_cancels(meshcat):
    panel, sim = _panel(meshcat)
    assert _read(panel, sim)["hold"][0] == 0
    click(meshcat, "Hold")
    assert _read(panel, sim)["hold"][0] == 1
    assert _read(panel, sim, periods=5)["hold"][0] == 1            # stays until clicked again
    click(meshcat, "Hold")
    assert _read(panel, sim)["hold"][0] == 0
    click(meshcat, "Hold")
    click(meshcat, "Hold")
    assert _read(panel, sim)["hold"][0] == 0
    assert not panel.holding(sim.get_context())


def test_push_uses_the_sliders_and_never_exceeds_30_newtons(meshcat):
    panel, sim = _panel(meshcat)
    slide(meshcat, controls.FORCE, 12.0)
    slide(meshcat, controls.AZIMUTH, 90.0)
    slide(meshcat, controls.ELEVATION, 0.0)
    assert np.allclose(_read(panel, sim)["push_force"], 0.0)       # not pushing yet
    click(meshcat, "Push")
    assert np.allclose(_read(panel, sim)["push_force"], [0.0, 12.0, 0.0], atol=1e-9)
    slide(meshcat, controls.ELEVATION, -90.0)                       # read live while pushing
    slide(meshcat, controls.FORCE, 80.0)                            # the slider stops at 30 N
    force = _read(panel, sim)["push_force"]
    assert np.allclose(force, [0.0, 0.0, -30.0], atol=1e-9)
    click(meshcat, "Push")
    assert np.allclose(_read(panel, sim)["push_force"], 0.0)
    planar, sim2 = _panel(meshcat, dims=2)
    slide(meshcat, controls.FORCE, 10.0)
    slide(meshcat, controls.AZIMUTH, 180.0)
    click(meshcat, "Push")
    assert np.allclose(_read(planar, sim2)["push_force"], [-10.0, 0.0], atol=1e-9)


def test_the_selector_buttons_and_the_knob_slider_choose_the_weighting(meshcat):
    panel, sim = _panel(meshcat, initial_lam=0.5)
    assert tuple(_read(panel, sim)["selection"]) == (1.0, 0.5)
    click(meshcat, weighting_button("GMM"))
    assert tuple(_read(panel, sim)["selection"]) == (0.0, 0.5)
    slide(meshcat, controls.KNOB, 0.8)                              # moving the knob selects it
    assert tuple(_read(panel, sim)["selection"]) == pytest.approx((2.0, 0.8))
    click(meshcat, weighting_button("tHSMM"))
    assert tuple(_read(panel, sim)["selection"]) == pytest.approx((1.0, 0.8))
    assert panel.selection(sim.get_context()) == (1, pytest.approx(0.8))
    sim.Initialize()                                                # a reset keeps the controls
    assert panel.selection(sim.get_context())[0] == 1


def test_reset_and_stop_end_the_advance_at_once_and_reset_lets_go(meshcat):
    panel, sim = _panel(meshcat)
    click(meshcat, "Hold")
    click(meshcat, "Push")
    _read(panel, sim)
    assert panel.holding(sim.get_context()) and panel.pushing(sim.get_context())
    click(meshcat, "Reset")
    t0 = sim.get_context().get_time()
    status = sim.AdvanceTo(t0 + 1.0)
    assert status.reason() == status.ReturnReason.kReachedTerminationCondition
    assert sim.get_context().get_time() < t0 + 2 * panel.period
    assert panel.requests(sim.get_context()) == (1, False)
    assert not panel.holding(sim.get_context()) and not panel.pushing(sim.get_context())
    click(meshcat, "Stop")
    status = sim.AdvanceTo(sim.get_context().get_time() + 1.0)
    assert status.reason() == status.ReturnReason.kReachedTerminationCondition
    assert panel.requests(sim.get_context()) == (1, True)


def test_bad_panel_arguments_are_named(meshcat):
    with pytest.raises(ValueError, match="distinct"):
        ControlPanel(meshcat, ["GMM", "GMM"])
    with pytest.raises(ValueError, match="knob_index"):
        ControlPanel(meshcat, LABELS, knob_index=3)
    with pytest.raises(ValueError, match="max_force"):
        ControlPanel(meshcat, LABELS, max_force=50.0)
    with pytest.raises(TypeError, match="Meshcat"):
        ControlPanel("http://localhost:7000", LABELS)


# ---- the switchable weighter ---------------------------------------------------------------------

def _drive(system, X, period, selections):
    """Steps ``system`` through positions X (one per sample) with ``selections`` [(index, lam)]."""
    ctx = system.CreateDefaultContext()
    system.get_input_port(0).FixValue(ctx, X[0])
    system.get_input_port(1).FixValue(ctx, np.asarray(selections[0], float))
    sim = Simulator(system, ctx)
    sim.Initialize()
    out = []
    for n, x in enumerate(X):
        system.get_input_port(0).FixValue(sim.get_mutable_context(), x)
        system.get_input_port(1).FixValue(sim.get_mutable_context(), np.asarray(selections[n], float))
        sim.AdvanceTo((n + 0.5) * period)
        out.append(system.GetOutputPort("weights").Eval(sim.get_context()).copy())
    return np.array(out)


def test_every_filter_runs_and_switching_picks_the_one_that_ran_all_along(planar_skill):
    skill = planar_skill
    X = _arcs(1, T=80, seed=3)[0]
    names = ("gmm", "thsmm", "hsmm")
    dut = SwitchableWeighter([skill.weighting(n) for n in names], skill.dt)
    assert not dut.HasDirectFeedthrough(0, 0)                       # position -> weights: sampled
    assert dut.HasDirectFeedthrough(1, 0)                           # selection -> weights: at once
    for i, name in enumerate(names):                                # fixed selection = that filter
        H = _drive(dut, X, skill.dt, [(i, 0.5)] * len(X))
        assert np.allclose(H, skill.weighting(name).run(X), atol=1e-12), name
    # the HsmmWeighter the experiments use gives the same weights (sampled)
    reference = HsmmWeighter(skill.weighting("thsmm"), skill.dt, sampled=True)
    ctx = reference.CreateDefaultContext()
    reference.get_input_port(0).FixValue(ctx, X[0])
    sim = Simulator(reference, ctx)
    sim.Initialize()
    sim.AdvanceTo(0.5 * skill.dt)
    assert np.allclose(reference.get_output_port(0).Eval(sim.get_context()),
                       _drive(dut, X[:1], skill.dt, [(1, 0.5)])[0])
    # switch from GMM to tHSMM at sample 30: from then on, tHSMM's weights as if it had driven all along
    H = _drive(dut, X, skill.dt, [(0, 0.5)] * 30 + [(1, 0.5)] * 50)
    assert np.allclose(H[:30], skill.weighting("gmm").run(X)[:30])
    assert np.allclose(H[30:], skill.weighting("thsmm").run(X)[30:])


def test_the_knob_keeps_its_clock_when_lam_moves(planar_skill):
    skill = planar_skill
    knob = KnobFilters(lambda lam: skill.weighting("timespace", time=lam), step=0.25)
    assert np.allclose(knob.values, [0, 0.25, 0.5, 0.75, 1.0]) and knob.at(0.6) is knob.filters[2]
    X = _arcs(1, T=60, seed=4)[0]
    lams = [0.0] * 20 + [1.0] * 20 + [0.5] * 20
    H = _drive(SwitchableWeighter([knob], skill.dt), X, skill.dt, [(0, lam) for lam in lams])
    state, expected = knob.filters[0].initial_state(), []
    for x, lam in zip(X, lams):                                     # one clock, lam read every sample
        state, h = knob.at(lam).advance(state, x)
        expected.append(h)
    assert np.allclose(H, expected)
    assert np.allclose(H[:20], skill.weighting("gmm").run(X)[:20])  # lam = 0 is GMM


def test_the_weighter_refuses_mixed_models(planar_skill):
    other = Skill.fit(_arcs(seed=1), 0.02, 3, stability="via_points", order=1)
    with pytest.raises(ValueError, match="disagree"):
        SwitchableWeighter([planar_skill.weighting("gmm"), other.weighting("gmm")], 0.02)
    with pytest.raises(TypeError, match="not a Weighting"):
        SwitchableWeighter(["gmm"], 0.02)


def test_the_selector_holds_the_papers_mechanisms_then_the_knob(planar_skill):
    s = make_selector(planar_skill)
    assert s.labels == ("TIME", "GMM", "HMM", "tHMM", "HSMM", "tHSMM", "knob")
    assert s.knob_index == 6 and s.index_of(None, 0.3, "hsmm") == 6 and s.index_of(None, None, "gmm") == 1
    extra = make_selector(planar_skill, WeightingChoice.parse("w1=0.3,w2=1"))
    assert extra.labels[6] == "generalized (w1=0.3, w2=1)" and extra.knob_index == 7
    assert extra.index_of(WeightingChoice.parse("w1=0.3,w2=1"), None, "gmm") == 6


# ---- the hand, the point, the clock --------------------------------------------------------------

def test_the_point_freezes_where_it_is_held_and_moves_with_a_push():
    point = LivePoint([0.0, 0.0], 0.1, admittance=0.5)
    ctx = point.CreateDefaultContext()
    point.GetInputPort("velocity_command").FixValue(ctx, [1.0, 0.0])
    point.GetInputPort("push_force").FixValue(ctx, [0.0, 0.0])
    point.GetInputPort("hold").FixValue(ctx, [0.0])
    sim = Simulator(point, ctx)
    sim.AdvanceTo(0.25)                                            # steps at 0, 0.1, 0.2
    position = point.GetOutputPort("position")
    assert np.allclose(position.Eval(sim.get_context()), [0.3, 0.0])
    point.GetInputPort("hold").FixValue(sim.get_mutable_context(), [1.0])
    sim.AdvanceTo(1.25)
    assert np.allclose(position.Eval(sim.get_context()), [0.3, 0.0])
    assert np.allclose(point.GetOutputPort("grab_point").Eval(sim.get_context()), [0.3, 0.0])
    assert point.GetOutputPort("held").Eval(sim.get_context())[0] == 1
    point.GetInputPort("hold").FixValue(sim.get_mutable_context(), [0.0])
    point.GetInputPort("push_force").FixValue(sim.get_mutable_context(), [0.0, 10.0])
    sim.AdvanceTo(1.35)                                            # one step: v + 0.5 N^-1 * 10 N
    assert np.allclose(position.Eval(sim.get_context()), [0.4, 0.5])
    assert point.GetOutputPort("held").Eval(sim.get_context())[0] == 0


def test_the_hand_holds_the_wam_within_a_centimetre_and_lets_go():
    from hsmm_drake.scenes.station import WamScenario, add_force_sources, make_wam_station, plant_of

    scenario = WamScenario()
    builder = DiagramBuilder()
    station = builder.AddSystem(make_wam_station(scenario))
    drive = builder.AddSystem(ConstantVectorSource([0.08, 0.0, 0.0]))     # the arm moves at 8 cm/s
    builder.Connect(drive.get_output_port(), station.GetInputPort("velocity_command"))
    hand = LiveHand(plant_of(station), scenario.end_effector_frame)
    add_force_sources(builder, station, [hand])
    diagram = builder.Build()
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    hand_ctx = hand.GetMyMutableContextFromRoot(ctx)
    hand.GetInputPort("hold").FixValue(hand_ctx, [0.0])
    hand.GetInputPort("push_force").FixValue(hand_ctx, np.zeros(3))
    tip = station.GetOutputPort("wam.tip_position")
    sim.Initialize()
    sim.AdvanceTo(0.5)
    hand.GetInputPort("hold").FixValue(hand_ctx, [1.0])
    sim.AdvanceTo(0.51)
    grab = hand.GetOutputPort("grab_point").Eval(hand_ctx).copy()
    assert hand.GetOutputPort("held").Eval(hand_ctx)[0] == 1
    distances = []
    for t in np.arange(0.52, 1.5, 0.02):
        sim.AdvanceTo(t)
        distances.append(np.linalg.norm(tip.Eval(station.GetMyContextFromRoot(ctx)) - grab))
    assert max(distances) < 0.01
    assert np.linalg.norm(hand.GetOutputPort("force").Eval(hand_ctx)) < 40.0
    hand.GetInputPort("hold").FixValue(hand_ctx, [0.0])
    sim.AdvanceTo(2.5)
    assert hand.GetOutputPort("held").Eval(hand_ctx)[0] == 0
    assert tip.Eval(station.GetMyContextFromRoot(ctx))[0] - grab[0] > 0.03      # it moves on
    hand.GetInputPort("push_force").FixValue(hand_ctx, [0.0, 30.0, 0.0])
    y0 = tip.Eval(station.GetMyContextFromRoot(ctx))[1]
    sim.AdvanceTo(3.0)
    assert tip.Eval(station.GetMyContextFromRoot(ctx))[1] - y0 > 0.01            # a 30 N push moves it
    assert np.allclose(hand.GetOutputPort("force").Eval(hand_ctx), [0.0, 30.0, 0.0])


def test_the_clock_measures_the_delay_behind_the_demonstrations():
    dt = 0.1
    reference = np.column_stack([np.arange(50) * 1.0, np.zeros(50)])       # 10 units/s for 4.9 s
    clock = TaskClock(reference, dt, dt, window=20)
    ctx = clock.CreateDefaultContext()
    clock.GetInputPort("held").FixValue(ctx, [0.0])
    sim = Simulator(clock, ctx)
    out = clock.GetOutputPort("clock")
    for n in range(20):                                                      # on time
        clock.GetInputPort("position").FixValue(sim.get_mutable_context(), reference[n])
        sim.AdvanceTo((n + 0.5) * dt)
    assert out.Eval(sim.get_context())[2] == pytest.approx(0.0, abs=1e-9)
    clock.GetInputPort("held").FixValue(sim.get_mutable_context(), [1.0])   # held for 1 s at sample 19
    for n in range(20, 30):
        sim.AdvanceTo((n + 0.5) * dt)
    elapsed, held, delay = out.Eval(sim.get_context())
    assert held == pytest.approx(1.0) and delay == pytest.approx(1.0)
    clock.GetInputPort("held").FixValue(sim.get_mutable_context(), [0.0])
    clock.GetInputPort("position").FixValue(sim.get_mutable_context(), reference[-1] + [5.0, 0.0])
    sim.AdvanceTo(6.05)                                                       # jumps to the end and stays
    delay_at_end = out.Eval(sim.get_context())[2]
    sim.AdvanceTo(9.05)
    assert out.Eval(sim.get_context())[2] == delay_at_end


# ---- whole sessions -------------------------------------------------------------------------------

class Script:
    """Clicks at given times (s simulated since the session began, across resets), injected
    between chunks (in the session's thread)."""

    def __init__(self, *steps):
        self.steps = list(steps)
        self.log = []

    def __call__(self, session):
        t = session.stats.simulated
        while self.steps and t >= self.steps[0][0]:
            _, name, value = (self.steps.pop(0) + (None,))[:3]
            if value is None:
                click(session.meshcat, name)
            else:
                slide(session.meshcat, name, value)
            self.log.append((t, name))


def test_a_point_session_holds_switches_resets_and_stops(planar_skill, tmp_path):
    lines = []
    script = Script((0.6, "Hold"), (1.6, "Hold"), (2.0, weighting_button("GMM")), (2.5, "Reset"), (3.0, "Stop"))
    session = LiveSession("s-shape", planar_skill, realtime_rate=0.0, log=lines.append, chunk=0.1)
    stats = session.run(on_tick=script)
    assert script.steps == [] and stats.real_time_factor > 1.0
    frames = session.frames()
    held = [f for f in frames if f.held]
    assert held and max(np.linalg.norm(f.position - f.grab_point) for f in held) == 0.0     # frozen
    assert max(f.t for f in held) - min(f.t for f in held) > 0.8
    after = [f for f in frames if f.t > max(f.t for f in held) + 0.2 and f.label == "HSMM"]
    assert np.linalg.norm(after[-1].position - held[-1].grab_point) > 1.0                   # moves on
    assert {f.label for f in frames} == {"HSMM", "GMM"}
    episodes = stats.episodes
    assert [e.ended for e in episodes] == ["reset", "stop"]
    assert episodes[0].held == pytest.approx(1.0, abs=0.15) and episodes[0].label == "GMM"
    assert episodes[1].label == "GMM"                                  # the selection survives the reset
    assert episodes[1].duration < 1.0 and not session.setup.panel.holding(session.simulator.get_context())
    assert lines[0].startswith("episode 1 (reset), GMM")


def test_a_session_restarts_when_the_task_ends(planar_skill):
    session = LiveSession("s-shape", planar_skill, realtime_rate=0.0, chunk=0.5)
    stats = session.run(episodes=2)
    assert [e.ended for e in stats.episodes] == ["task end", "task end"]
    assert stats.episodes[0].duration == pytest.approx(session.setup.duration, abs=1e-6)
    assert float(stats.episodes[0].notes["distance to the goal"]) < 1.0
    frames = session.frames()
    assert frames[0].episode == 1 and frames[-1].episode == 2
    restart = next(f for f in frames if f.episode == 2)
    assert restart.t == 0.0 and np.allclose(restart.position, planar_skill.start)     # from the start again


def test_a_background_session_reports_its_url_and_stops_on_request(planar_skill):
    session = LiveSession("s-shape", planar_skill, realtime_rate=1.0)
    session.start()
    url = session.wait_ready(timeout=60)
    assert url.startswith("http://") and session.is_running()
    session.request_stop()
    stats = session.join(timeout=30)
    assert not session.is_running() and stats.real_time_factor == pytest.approx(1.0, abs=0.5)
    assert session.meshcat is None and session.setup is None       # released in its own thread
    del session
    gc.collect()                                                    # nothing Meshcat is left to die here


def _line_skill(start, direction, seconds=2.0, dt=0.02, via=None):
    """A skill learned from three straight demonstrations (through ``via`` first, if given)."""
    t = np.linspace(0.0, 1.0, int(seconds / dt))[:, None]
    points = [np.asarray(start, float)] + ([] if via is None else [np.asarray(via, float)])
    ends = points[1:] + [points[-1] + np.asarray(direction, float)]
    path = np.vstack([a + t * (b - a) for a, b in zip(points, ends)])
    demos = [path + off for off in ([0, 0, 0], [0, 0.002, 0], [0.002, 0, 0])]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return Skill.fit(demos, dt, 3, stability="via_points", order=1)


def test_a_robot_session_holds_the_hand_within_a_centimetre(meshcat):
    from hsmm_drake.scenes.railway_task import track

    railway = track()
    demos_start = railway.coupling_point(0.0)
    skill = _line_skill(demos_start, railway.coupling_point(0.05) - demos_start, seconds=1.5)
    script = Script((0.4, "Hold"), (1.4, "Hold"), (2.0, "Stop"))
    session = LiveSession("railway", skill, realtime_rate=0.0)
    stats = session.run(on_tick=script)
    held = [f for f in session.frames() if f.held]
    assert len(held) >= 0.9 / session.setup.view.period          # a second of frames
    assert max(np.linalg.norm(f.position - f.grab_point) for f in held) < 0.01
    assert stats.episodes[-1].notes["train"] == "on track"
    assert [f for f in session.frames() if not f.derailed]


def test_a_melody_session_lights_a_button_while_it_is_pressed(tmp_path):
    from hsmm_drake.scenes.melody import BUTTON_TOP, BUTTON_XY, MelodyTask
    from hsmm_drake.scenes.station import make_wam_station

    station = make_wam_station(MelodyTask().scenario())
    start = station.GetOutputPort("wam.tip_position").Eval(station.CreateDefaultContext())
    above = np.array([*BUTTON_XY["button_white"], BUTTON_TOP + 0.05])
    skill = _line_skill(start, [0.0, 0.0, -0.09], seconds=1.0, via=above)   # over the white cap, then down
    session = LiveSession("melody", skill, realtime_rate=0.0, sound=False, out=tmp_path)
    session.run(on_tick=Script((2.5, "Stop")))
    meshcat, view = session.meshcat, session.setup.view
    for path in ("/live/lights/button_white", "/live/gaussians/0", "/live/demos/0", "/live/bars/bar/2",
                 "/live/hand", "/live/text", "/live/trail"):
        assert meshcat.HasPath(path), path
    frames = session.frames()
    assert any(f.pressed[0] == 1 for f in frames) and all(f.pressed[1:].sum() == 0 for f in frames)
    assert view._sent["/live/lights/button_white"] == bool(frames[-1].pressed[0] == 1)
    notes = session.stats.episodes[-1].notes
    assert notes["presses"].startswith("white")
    assert (tmp_path / "live_melody_episode1.wav").stat().st_size > 1000 and notes["wav"].endswith(".wav")


def test_build_live_refuses_a_skill_of_the_wrong_dimension(planar_skill, meshcat):
    with pytest.raises(ValueError, match="3-D skill"):
        build_live("melody", planar_skill, meshcat)
    with pytest.raises(ValueError, match="unknown task"):
        build_live("piano", planar_skill, meshcat)
    with pytest.raises(ValueError, match="lam"):
        build_live("s-shape", planar_skill, meshcat, lam=1.5)
    reference = reference_path(planar_skill)
    assert 80 < len(reference) <= 100 and reference.shape[1] == 2


# ---- the command line ------------------------------------------------------------------------------

def test_the_live_command(planar_skill, meshcat, tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["live", "--help"])
    text = capsys.readouterr().out
    for option in ("--task", "--port", "--weighting", "--time", "--model", "--duration", "--realtime-rate"):
        assert option in text
    model = planar_skill.save(tmp_path / "arc.npz", {"task": "s-shape"})
    assert main(["live", "--task", "s-shape", "--model", str(model), "--duration", "1.5", "--realtime-rate", "0",
                 "--time", "0.7", "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "open http://" in out and "real-time factor" in out and "knob" in out
    assert main(["live", "--task", "melody", "--model", str(model), "--duration", "1"]) == 2
    assert "s-shape task" in capsys.readouterr().err
    assert main(["live", "--task", "s-shape", "--model", str(model), "--time", "2"]) == 2
    assert "--time" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["live", "--task", "s-shape", "--weighting", "gmm", "--time", "0.5"])
    assert "not allowed with" in capsys.readouterr().err
    busy = str(meshcat.port())                                      # a port this test's Meshcat holds
    assert main(["live", "--task", "s-shape", "--model", str(model), "--port", busy, "--duration", "1"]) == 2
    assert f"cannot start Meshcat on port {busy}" in capsys.readouterr().err


def test_the_clock_reads_no_delay_without_a_hold():
    """A reproduction slower than the demonstrations (and an arm that lags its command) is late
    from the start; that offset is not a hold's, so the clock shows only what a hold adds."""
    dt = 0.1
    reference = np.column_stack([np.arange(100) * 1.0, np.zeros(100)])
    clock = TaskClock(reference, dt, dt, window=20)
    ctx = clock.CreateDefaultContext()
    clock.GetInputPort("held").FixValue(ctx, [0.0])
    sim = Simulator(clock, ctx)
    out = clock.GetOutputPort("clock")
    x = 0.0
    for n in range(40):                                                      # at 80 % of the taught speed
        clock.GetInputPort("position").FixValue(sim.get_mutable_context(), [x, 0.0])
        sim.AdvanceTo((n + 0.5) * dt)
        x += 0.8
        assert out.Eval(sim.get_context())[2] == pytest.approx(0.0, abs=1e-9)
    clock.GetInputPort("held").FixValue(sim.get_mutable_context(), [1.0])   # held 1 s where it is
    for n in range(40, 50):
        sim.AdvanceTo((n + 0.5) * dt)
    assert out.Eval(sim.get_context())[2] == pytest.approx(1.0, abs=0.11)
