"""Teach mode of the live session (hsmm_drake.live.teach): the recordings' checks and files, the
panel that moves the hand, and a whole session driven by injected clicks (record two
demonstrations, learn, reproduce) without a browser."""

import warnings

import numpy as np
import pytest
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator

from hsmm_drake.data import load_demonstrations
from hsmm_drake.live.teach import (LEARN, MIN_DURATION, RECORD, SAVE, SLIDERS, STOP_RECORD, TeachPanel, TeachSession,
                                   check_recording, check_recordings, learn_from_recordings, save_recording)
from injected import click, slide


@pytest.fixture(scope="module")
def meshcat():
    return Meshcat()


def _path(duration=2.0, length=0.1, dt=0.002):
    t = np.arange(0.0, duration, dt)
    p = np.column_stack([0.1 + length * t / duration, 0.05 * np.sin(t), np.full_like(t, 0.9)])
    return t, p


# ---- bad recordings ----------------------------------------------------------------------------

def test_a_short_recording_is_refused():
    t, p = _path(duration=0.5)
    with pytest.raises(ValueError, match=r"recording 3 is too short \(0.5 s\): record at least 1 s"):
        check_recording(t, p, 3)
    with pytest.raises(ValueError, match="too short"):
        check_recording(t[:1], p[:1])


def test_a_recording_where_the_arm_never_moved_is_refused():
    t, p = _path()
    still = np.tile(p[:1], (len(t), 1)) + 0.001 * np.sin(t)[:, None]
    with pytest.raises(ValueError, match=r"recording 2: the arm never moved \(2 mm\)"):
        check_recording(t, still, 2)


def test_a_malformed_recording_is_refused():
    t, p = _path()
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        check_recording(t, p[:, :2])
    p[5, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        check_recording(t, p)


def test_too_few_recordings_to_learn():
    with pytest.raises(ValueError, match=r"too few recordings \(1\): record at least 2"):
        check_recordings(["a.csv"])
    with pytest.raises(ValueError, match="too few"):
        learn_from_recordings([], "melody")


def test_a_good_recording_passes_and_its_file_is_a_demonstration(tmp_path):
    t, p = _path()
    check_recording(t + 5.0, p)
    path = save_recording(tmp_path / "demo.csv", t + 5.0, p)
    (demo,), dt = load_demonstrations([path], time_column=True)
    assert dt == pytest.approx(0.002, rel=1e-3)
    assert np.allclose(demo, p, atol=1e-6)
    from hsmm_drake.cli import main

    paths = [save_recording(tmp_path / f"d{i}.csv", t, p + 0.002 * i) for i in range(2)]
    assert main(["fit", *map(str, paths), "--time-column", "--states", "3", "-o", str(tmp_path / "m.npz")]) == 0
    assert (tmp_path / "m.npz").is_file()


# ---- the panel ----------------------------------------------------------------------------------

def test_the_panel_moves_the_hand_by_keys_and_sliders_and_records(meshcat):
    start = np.array([0.1, 0.0, 1.0])
    panel = TeachPanel(meshcat, start, period=0.02, step=0.01, max_speed=0.25)
    simulator = Simulator(panel)
    context = simulator.get_mutable_context()
    simulator.AdvanceTo(0.05)
    assert np.allclose(panel.target(context), start) and not panel.recording(context)
    for _ in range(3):
        click(meshcat, "hand +x")
    click(meshcat, "hand down")
    click(meshcat, RECORD)
    simulator.AdvanceTo(0.1)
    assert 0 < np.linalg.norm(panel.target(context) - start) <= 0.25 * 0.06 + 1e-9     # at 0.25 m/s at most
    assert panel.recording(context)
    simulator.AdvanceTo(0.4)
    assert np.allclose(panel.target(context), start + [0.03, 0.0, -0.01])
    assert meshcat.GetSliderValue(SLIDERS[0]) == pytest.approx(0.13)        # the slider shows the hand
    slide(meshcat, SLIDERS[1], 0.3)                                         # far: the hand goes at 0.25 m/s
    simulator.AdvanceTo(0.8)
    y = panel.target(context)[1]
    assert 0.05 < y < 0.25 * 0.42 + 1e-9
    simulator.AdvanceTo(2.0)
    assert panel.target(context)[1] == pytest.approx(0.3)
    click(meshcat, STOP_RECORD)
    simulator.AdvanceTo(2.1)
    assert not panel.recording(context)
    slide(meshcat, SLIDERS[2], 5.0)                                          # beyond the reach: clipped
    simulator.AdvanceTo(5.5)
    assert panel.target(context)[2] == pytest.approx(1.0 + 0.4)


# ---- a whole session, without a browser ---------------------------------------------------------

def test_teach_record_learn_reproduce_by_injected_clicks(tmp_path):
    """Record two demonstrations (one refused first, too short), Learn (refused first, too few),
    reproduce the learned skill: its path stays within 10 % of the recorded paths' span."""
    plan = [(0.2, RECORD), (0.5, STOP_RECORD), (0.6, LEARN)]
    for t0 in (0.8, 4.4):
        plan += [(t0, RECORD)] + [(t0 + 0.2 + 0.1 * k, "hand +x") for k in range(8)]
        plan += [(t0 + 1.2 + 0.1 * k, "hand -y") for k in range(8)] + [(t0 + 2.6, STOP_RECORD), (t0 + 2.8, "HOME")]
    plan += [(8.2, LEARN)]
    step = {"i": 0, "start": None}

    def tick(session):
        if session.phase not in ("teach", "learning"):
            return
        context = session.simulator.get_context()
        if step["start"] is None:
            step["start"] = session.teach.panel.target(context)
        while step["i"] < len(plan) and plan[step["i"]][0] <= context.get_time():
            name = plan[step["i"]][1]
            step["i"] += 1
            if name == "HOME":
                for i, slider in enumerate(SLIDERS):
                    slide(session.meshcat, slider, step["start"][i])
            else:
                click(session.meshcat, name)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        session = TeachSession("melody", out=tmp_path, n_states=4, realtime_rate=0.0, sound=False)
        session.run(wall_time=240, on_tick=tick, episodes=1)
    messages = "\n".join(session.messages)
    assert "recording 1 is too short" in messages and "too few recordings (0)" in messages
    assert len(session.recordings) == 2 and session.phase == "done"
    assert session.model_path is not None and session.model_path.is_file()
    assert session.skill.n_states == 4
    recorded = [np.loadtxt(p, delimiter=",", skiprows=1)[:, 1:] for p in session.recordings]
    assert all(len(r) * 0.002 >= MIN_DURATION for r in recorded)
    points = np.vstack(recorded)
    span = float(np.linalg.norm(np.ptp(points, axis=0)))
    assert span > 0.1
    reproduced = np.array([f.position for f in session.frames()])
    assert len(reproduced) > 100
    distance = np.array([np.min(np.linalg.norm(points - x, axis=1)) for x in reproduced])
    assert distance.max() <= 0.1 * span
    ends = np.mean([r[-1] for r in recorded], axis=0)
    assert np.linalg.norm(reproduced[-1] - ends) <= 0.1 * span
    assert SAVE in session.meshcat.GetButtonNames()


def test_cli_teach_errors(tmp_path, capsys):
    from hsmm_drake.cli import main

    assert main(["live", "--teach", "--task", "s-shape", "--out", str(tmp_path)]) == 2
    assert "teach mode is for the robot tasks" in capsys.readouterr().err
    assert main(["live", "--teach", "--model", str(tmp_path / "m.npz"), "--out", str(tmp_path)]) == 2
    assert "give --teach or --model, not both" in capsys.readouterr().err
