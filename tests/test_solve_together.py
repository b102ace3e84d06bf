"""Fits run together (learning.solve_together): the same results as one after another, a program
solved without the GIL exactly as by a plain Solve, errors handed back in order, and a skill
learned with them identical to one learned serially."""

import threading

import numpy as np
import pytest

from hsmm_drake.learning import solve_together
from hsmm_drake.learning.second_order import fit_second_order_systems, state_of
from hsmm_drake.learning.stable_ds import StableFitError
from hsmm_drake.shapes import make_shape
from hsmm_drake.skill import Skill


def second_order_problem(seed, K=3):
    demos, dt = make_shape("stem", n_demos=3, n_samples=120, dt=0.01, seed=seed)
    states = [state_of(x, dt) for x in demos]
    acc = [np.gradient(z[:, 2:], dt, axis=0) for z in states]
    rng = np.random.default_rng(seed)
    weights = [rng.dirichlet(np.ones(K), size=len(z)) for z in states]
    return states, acc, weights, dict(duration=1.2, eps=0.3, step=dt, target=[None] * (K - 1) + [demos[0][-1]])


def test_fits_run_together_equal_the_same_fits_one_after_another(monkeypatch):
    problems = [second_order_problem(seed) for seed in range(4)]
    calls = [lambda p=p, w=w: fit_second_order_systems(*p[:3], omega=w, **p[3]) for p in problems for w in (2.0, 5.0)]
    together = solve_together.run_together(calls)
    monkeypatch.setenv("HSMM_DRAKE_THREADS", "1")
    serial = solve_together.run_together(calls)
    assert len(together) == len(serial) == 8
    for a, b in zip(together, serial):
        assert np.array_equal(a.A, b.A) and np.array_equal(a.b, b.b)       # bit for bit


def test_a_program_solved_without_the_lock_is_the_one_solve_returns():
    captured = []
    real = solve_together.solve
    with pytest.MonkeyPatch.context() as patch:     # catch the programs of a fit
        patch.setattr(solve_together, "solve", lambda *a: captured.append(a) or real(*a))
        problem = second_order_problem(3)
        fit_second_order_systems(*problem[:3], omega=3.0, **problem[3])
    assert captured
    solver, prog, z, z_init, options = captured[0]
    released = real(solver, prog, z, z_init, options)
    prog.SetInitialGuess(z, z_init)
    held = solver.Solve(prog, None, options)
    assert released.is_success() and held.is_success()
    assert np.array_equal(released.GetSolution(z), held.GetSolution(z))    # bit for bit
    assert released.get_optimal_cost() == held.get_optimal_cost()


def test_errors_come_back_in_order_and_other_calls_still_finish():
    problem = second_order_problem(0)
    out = solve_together.run_together([
        lambda: fit_second_order_systems(*problem[:3], omega=3.0, **problem[3]),
        lambda: (_ for _ in ()).throw(ValueError("bad weights")),
        lambda: (_ for _ in ()).throw(StableFitError("no fit")),
        lambda: fit_second_order_systems(*problem[:3], omega=4.0, **problem[3]),
    ])
    assert isinstance(out[1], ValueError) and "bad weights" in str(out[1])
    assert isinstance(out[2], StableFitError)
    assert out[0].A.shape == out[3].A.shape == (3, 4, 4)


def test_calls_nest_and_leave_no_thread_behind():
    problem = second_order_problem(1)
    before = threading.active_count()

    def inner():
        return solve_together.run_together([lambda w=w: fit_second_order_systems(*problem[:3], omega=w, **problem[3])
                                            for w in (2.0, 3.0)])

    out = solve_together.run_together([inner, inner, lambda: 7])
    assert out[2] == 7 and all(len(o) == 2 for o in out[:2])
    assert np.array_equal(out[0][1].A, out[1][1].A)
    assert threading.active_count() == before


@pytest.mark.parametrize("threads", ["1", "2"])
def test_a_skill_learned_with_fits_together_is_the_serial_one(monkeypatch, threads):
    demos, dt = make_shape("hook", n_demos=4, n_samples=150, dt=0.01, seed=2)
    monkeypatch.setenv("HSMM_DRAKE_THREADS", threads)
    skill = Skill.fit(demos, dt, 6)
    monkeypatch.setenv("HSMM_DRAKE_THREADS", "1")
    serial = Skill.fit(demos, dt, 6)
    assert skill.stability == serial.stability
    assert np.array_equal(skill.systems.A, serial.systems.A)
    assert sorted(skill.banks) == sorted(serial.banks)
    for name in skill.banks:
        assert np.array_equal(skill.banks[name].A, serial.banks[name].A), name
