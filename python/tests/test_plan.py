"""Mission.plan: the CLI's plans bit for bit, settings, progress, interrupts, Plan."""

import _thread
import json
import threading
import time

import numpy as np
import pytest

import stlc
from conftest import SPECS, without_timings

FAST = dict(max_iter=80, restarts=1, k_steps=0, polish="never")
FAST_FLAGS = ["--max-iter", "80", "--restarts", "1", "--k-steps", "0", "--polish", "never"]


@pytest.mark.parametrize(
    "spec,agents",
    [("reach_avoid.stl", 2), ("reach_avoid_until.stl", None), ("surveillance.stl", None),
     ("swarm.stl", 3)],
)
@pytest.mark.parametrize("solver", ["fbdl", "centralized"])
def test_plan_equals_the_cli_bit_for_bit(cli_plan, spec, agents, solver):
    size = ["--agents", str(agents)] if agents else []
    iters = "80" if solver == "fbdl" else "15"
    flags = ["--max-iter", iters, "--restarts", "1", "--k-steps", "0", "--polish", "never"]
    want = cli_plan(SPECS / spec, *size, "--seed", "4", "--solver", solver, *flags)
    m = stlc.load(SPECS / spec, agents=agents)
    got = m.plan(seed=4, solver=solver, **{**FAST, "max_iter": int(iters)})
    assert without_timings(json.loads(got.to_json())) == without_timings(want)
    assert got.robustness == want["robustness"]


@pytest.mark.parametrize("central", ["spg", "sqp"])
def test_the_centralized_algorithm_is_the_cli_flag(cli_plan, central):
    flags = ["--max-iter", "20", "--restarts", "1", "--improve", "1", "--finish", "2"]
    want = cli_plan(SPECS / "reach_avoid.stl", "--agents", "2", "--seed", "5",
                    "--solver", "centralized", "--central", central, *flags)
    got = stlc.load(SPECS / "reach_avoid.stl", agents=2).plan(
        seed=5, solver="centralized", central=central, max_iter=20, restarts=1, improve=1,
        finish=2)
    assert without_timings(json.loads(got.to_json())) == without_timings(want)


def test_the_default_plan_equals_the_cli(cli_plan):
    want = cli_plan(SPECS / "reach_avoid.stl", "--agents", "2", "--seed", "3")
    p = stlc.load(SPECS / "reach_avoid.stl", agents=2).plan(seed=3)
    assert without_timings(json.loads(p.to_json())) == without_timings(want)
    assert p.satisfied and p.robustness > 0
    assert p.solver == "fbdl" and p.stop == want["stop"] and p.complete


def test_settings_are_the_cli_flags(cli_plan, tmp_path):
    flags = ["--alpha", "0.02", "--gamma", "0.5", "--groups", "1", "--block", "2",
             "--polish", "never", "--projection", "clarabel", "--k", "80",
             "--patience", "30", "--threshold", "0.001", "--budget", "150"]
    want = cli_plan(SPECS / "reach_avoid.stl", "--agents", "3", "--seed", "9", *flags)
    got = stlc.load(SPECS / "reach_avoid.stl", agents=3).plan(
        seed=9, alpha=0.02, gamma=0.5, groups=1, block=2, polish=False, projection="clarabel",
        k=80, patience=30, threshold=0.001, budget=150)
    assert without_timings(json.loads(got.to_json())) == without_timings(want)
    assert got.k == 80


def test_starts_and_threads(cli_plan, tmp_path):
    starts = [[-1.5, -1.5, 0.5], [-1.5, 1.2, 1.5]]
    path = tmp_path / "starts.json"
    path.write_text(json.dumps({"starts": starts}))
    want = cli_plan(SPECS / "reach_avoid.stl", "--agents", "2", "--starts", path, *FAST_FLAGS)
    m = stlc.load(SPECS / "reach_avoid.stl", agents=2)
    one = m.plan(starts=np.array(starts), threads=1, **FAST)
    two = m.plan(starts=starts, threads=2, **FAST)
    assert without_timings(json.loads(one.to_json())) == without_timings(want)
    assert without_timings(json.loads(two.to_json())) == without_timings(want)
    assert np.array_equal(one.starts, np.array(starts))
    assert np.array_equal(one.waypoints[:, 0], np.array(starts))


def test_plan_arrays_and_round_trip():
    m = stlc.load(SPECS / "reach_avoid.stl", agents=2)
    p = m.plan(seed=1, **FAST)
    assert p.waypoints.shape == (2, m.segments + 1, 3)
    for arr in (p.positions, p.velocities, p.accelerations):
        assert arr.shape == (2, m.samples, 3) and arr.dtype == np.float64
    assert p.agents == m.agents
    assert p.history[0]["iter"] == 0 and len(p.history) == p.iterations + 1
    assert set(p.history[0]) == {"iter", "robustness", "smooth_robustness", "time_s"}
    assert p.phases[0]["solver"] == "fbdl"
    assert p.lowest[0]["robustness"] == p.robustness
    assert [d["term"] for d in p.lowest] == [c.text for c in m.eval(p).lowest_conjuncts]
    assert (p.t_term or 0) > 0
    again = stlc.Plan.from_json(p.to_json())
    assert again.to_json() == p.to_json()
    assert m.eval(p).robustness == p.robustness
    assert "Plan(solver='fbdl', agents=2" in repr(p)
    with pytest.raises(stlc.Error) as info:
        stlc.Plan.from_json('{"dt": 0.05, "agents": []}')
    assert "`agents` is empty" in str(info.value)
    with pytest.raises(stlc.Error):
        stlc.Plan.from_json("{")


def test_bad_settings_are_named():
    m = stlc.load(SPECS / "reach_avoid.stl", agents=2)
    with pytest.raises(stlc.PlanError, match="`alpha` must be a positive number, found -1"):
        m.plan(alpha=-1)
    with pytest.raises(stlc.PlanError, match="`groups` must be between 1 and 2"):
        m.plan(groups=3)
    with pytest.raises(stlc.PlanError, match="`max_iter` must be at least 1"):
        m.plan(max_iter=0)
    with pytest.raises(stlc.PlanError, match="`solver`"):
        m.plan(solver="ipopt")
    with pytest.raises(stlc.PlanError, match="`polish`"):
        m.plan(polish="sometimes")
    with pytest.raises(stlc.PlanError, match="`central` must be \"spg\" or \"sqp\""):
        m.plan(central="ipopt")
    with pytest.raises(TypeError, match="unexpected keyword argument 'alpah'"):
        m.plan(alpah=0.1)
    with pytest.raises(TypeError, match="`budget` must be a whole number"):
        m.plan(budget=1.5)
    with pytest.raises(TypeError, match="`restarts` must be a whole number"):
        m.plan(restarts=True)
    with pytest.raises(stlc.PlanError, match=r"`starts` must have shape \(agents, 3\)"):
        m.plan(starts=[0, 0, 0])
    with pytest.raises(stlc.PlanError, match="2 starts given for 2 agents|3 starts given"):
        m.plan(starts=np.zeros((3, 3)))
    with pytest.raises(stlc.PlanError, match="not a finite point") as info:
        m.plan(starts=[[0, 0, np.nan], [1, 1, 1]])
    assert info.value.diagnostics[0].code == "stlc::plan-start"
    with pytest.raises(stlc.PlanError, match="infeasible"):
        m.plan(starts=[[9, 9, 9], [1, 1, 1]])
    with pytest.raises(ValueError, match="`k` must be a positive number"):
        m.plan(k=0)
    with pytest.raises(ValueError, match="smoothing"):
        m.plan(smoothing="hard")


def test_progress_sees_every_iterate_and_can_stop():
    m = stlc.load(SPECS / "reach_avoid.stl", agents=2)
    seen = []
    p = m.plan(seed=2, progress=lambda i, best: seen.append((i, best)), **FAST)
    assert [i for i, _ in seen] == list(range(p.iterations + 1))
    assert seen[-1][1] == max(h["robustness"] for h in p.history)
    p = m.plan(seed=2, progress=lambda i, best: i < 10, **FAST)
    assert (p.iterations, p.stop, p.complete) == (10, "Interrupted", False)
    assert json.loads(p.to_json())["complete"] is False

    class Boom(Exception):
        pass

    def fail(i, best):
        if i == 3:
            raise Boom("from the callback")

    with pytest.raises(Boom, match="from the callback"):
        m.plan(seed=2, progress=fail)


LONG = dict(max_iter=1_000_000, budget=1_000_000, patience=1_000_000, restarts=0, polish="never")


def test_ctrl_c_raises_keyboard_interrupt():
    m = stlc.load(SPECS / "swarm.stl", agents=16)
    timer = threading.Timer(0.5, _thread.interrupt_main)
    timer.start()
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        m.plan(seed=1, **LONG)
    timer.cancel()
    assert time.monotonic() - t0 < 60  # a plan of a million iterations would take hours


def test_the_gil_is_released_while_planning():
    m = stlc.load(SPECS / "swarm.stl", agents=16)
    count = 0
    stop = threading.Event()

    def spin():
        nonlocal count
        while not stop.is_set():
            count += 1

    worker = threading.Thread(target=spin)
    worker.start()
    try:
        m.plan(seed=1, threads=1, **{**LONG, "max_iter": 600})
    finally:
        stop.set()
        worker.join()
    # With the GIL held for the whole plan the thread would have run only at the progress
    # callbacks; released, it spins freely.
    assert count > 1_000_000, count


def test_a_time_budget():
    m = stlc.load(SPECS / "reach_avoid.stl", agents=2)
    p = m.plan(seed=2, time_budget=0.3, polish="never", finish=0)
    assert p.stop == "TimeBudget" and p.t_term >= 0.3
    # With the finishing phase the runs get 90% of the budget, the phase at most the rest.
    p = m.plan(seed=2, time_budget=0.3, polish="never")
    assert p.stop == "TimeBudget" and 0.27 <= p.t_term <= 0.4, p.t_term
    assert p.phases[-1]["solver"] == "finish"
    with pytest.raises(stlc.PlanError, match="`time_budget` must be a positive number"):
        m.plan(time_budget=0)
