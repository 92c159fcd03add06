"""Mission.eval and Mission.gradient: the CLI's numbers, numpy in and out, errors."""

import json

import numpy as np
import pytest

import stlc
from conftest import SPECS

SPECS_AND_SIZES = [
    ("reach_avoid.stl", ["--agents", "2"]),
    ("reach_avoid_until.stl", []),
    ("surveillance.stl", []),
    ("swarm.stl", ["--agents", "3"]),
]


def mission_of(spec, args):
    agents = int(args[1]) if args else None
    return stlc.load(SPECS / spec, agents=agents)


def short(args):
    return [*args, "--max-iter", "60", "--restarts", "0", "--k-steps", "0", "--polish", "never"]


@pytest.mark.parametrize("spec,args", SPECS_AND_SIZES)
def test_eval_equals_the_cli_bit_for_bit(cli, cli_plan, tmp_path, spec, args):
    doc = cli_plan(SPECS / spec, *short(args), "--seed", "5")
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(doc))
    r = cli("eval", SPECS / spec, path, "--json")
    assert r.returncode in (0, 3), r.stderr
    want = json.loads(r.stdout)
    m = mission_of(spec, args)
    p = np.array([a["p"] for a in doc["agents"]])
    v = np.array([a["v"] for a in doc["agents"]])
    a = np.array([a["a"] for a in doc["agents"]])
    for got in [m.eval(p, v, a), m.eval(doc), m.eval(json.dumps(doc)),
                m.eval(stlc.Plan.from_json(json.dumps(doc))),
                m.eval({"positions": p, "velocities": v, "accelerations": a})]:
        assert got.robustness == want["robustness"]
        assert got.smooth_robustness == want["smooth_robustness"]
        assert got.delta == want["delta"]
        assert got.satisfied == want["satisfied"]
    # The lowest terms, as `--json` lists them.
    lows = m.eval(p, v, a).lowest_conjuncts
    assert [(c.text, c.agents, c.value, c.time) for c in lows] == [
        (w["term"], w["agents"], w["robustness"], w["time_s"]) for w in want["lowest"]
    ]
    # The lowest conjunct, as the text output names it.
    text = cli("eval", SPECS / spec, path).stdout
    low = m.eval(p, v, a).lowest
    line = [ln for ln in text.splitlines() if ln.startswith(("lowest conjunct", "mission"))][0]
    assert low.text in line
    assert float(line.split("at t = ")[1].removesuffix(" s")) == pytest.approx(low.time, abs=1e-9)
    assert low.time == low.sample * m.dt
    assert low.value == m.eval(p, v, a).robustness
    lows = m.eval(p, v, a).lowest_conjuncts
    assert lows[0].text == low.text and lows == sorted(lows, key=lambda c: c.value)


def test_smoothing_options_match_the_cli(cli, cli_plan, tmp_path):
    doc = cli_plan(SPECS / "reach_avoid.stl", *short(["--agents", "2"]), "--seed", "2")
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(doc))
    r = cli("eval", SPECS / "reach_avoid.stl", path, "--json", "--k", "120", "--smoothing", "under")
    want = json.loads(r.stdout)
    got = stlc.load(SPECS / "reach_avoid.stl", agents=2).eval(doc, k=120, smoothing="under")
    assert (got.smooth_robustness, got.delta, got.k) == (want["smooth_robustness"], want["delta"], 120)


RTAMT_STYLE = """
region U = box([1, -1, 0], [2, 1, 2]);
agent a { start = [0, 0, 1]; }
mission always[0, 10s] !(a in U);
"""


def test_a_formula_and_a_numpy_trace_in_a_few_lines():
    # As with RTAMT: a formula, a trace, a number.
    m = stlc.compile(RTAMT_STYLE)
    t = np.arange(m.samples) * m.dt                   # 0, 0.05, ..., 10 s
    x = np.stack([0.05 * t, 0 * t, 1 + 0 * t], axis=-1)  # x goes 0 -> 0.5 m
    r = m.eval(x[None])                                # shape (1 agent, samples, 3)
    assert r.satisfied
    assert r.robustness == pytest.approx(0.5, abs=1e-12)  # 0.5 m from U at t = 10 s
    assert r.lowest.time == pytest.approx(10.0)
    assert "Robustness(robustness=0.5" in repr(r)


def test_arrays_of_other_dtypes_and_layouts_are_converted():
    m = stlc.compile(RTAMT_STYLE)
    x = np.zeros((1, m.samples, 3), dtype=np.int32)
    assert m.eval(x).robustness == 1.0
    f = np.asfortranarray(np.zeros((1, m.samples, 3)))
    assert m.eval(f).robustness == 1.0
    assert m.eval(np.zeros((1, m.samples + 50, 3))).robustness == 1.0  # extra samples ignored
    assert m.eval(x.tolist()).robustness == 1.0


def test_bad_shapes_nan_and_missing_signals_are_errors():
    m = stlc.compile(RTAMT_STYLE)
    n = m.samples
    with pytest.raises(ValueError, match=rf"shape \(agents, samples, 3\), found \({n}, 3\)"):
        m.eval(np.zeros((n, 3)))
    with pytest.raises(ValueError, match=rf"shape \(agents, samples, 3\), found \(1, {n}, 2\)"):
        m.eval(np.zeros((1, n, 2)))
    with pytest.raises(ValueError, match="`velocities` has shape"):
        m.eval(np.zeros((1, n, 3)), np.zeros((1, n - 1, 3)))
    with pytest.raises(stlc.TrajectoryError) as info:
        m.eval(np.zeros((2, n, 3)))
    assert info.value.diagnostics[0].code == "stlc::traj-agent"
    with pytest.raises(stlc.TrajectoryError) as info:
        m.eval(np.zeros((1, 10, 3)))
    assert info.value.diagnostics[0].code == "stlc::traj-short"
    x = np.zeros((1, n, 3))
    x[0, 7, 1] = np.nan
    with pytest.raises(stlc.TrajectoryError, match=r"positions\[0, 7, 1\] is NaN"):
        m.eval(x)
    with pytest.raises(stlc.TrajectoryError) as info:
        m.eval({"dt": 0.05, "agents": [{"name": "a", "p": [[0, 0, float("nan")]] * n}]})
    assert info.value.diagnostics[0].code == "stlc::traj-non-finite"
    assert info.value.diagnostics[0].line == 1
    v = stlc.compile("agent a { start = [0, 0, 0]; }\nmission always[0, 1] a.vel.x <= 1;\n")
    with pytest.raises(stlc.TrajectoryError, match="no velocities are given") as info:
        v.eval(np.zeros((1, v.samples, 3)))
    assert info.value.diagnostics[0].code == "stlc::traj-missing-signal"
    assert v.eval(np.zeros((1, v.samples, 3)), np.zeros((1, v.samples, 3))).satisfied
    with pytest.raises(stlc.TrajectoryError) as info:
        m.eval('{"dt": 0.05, "agents": [}')
    assert info.value.diagnostics[0].code == "stlc::traj-format"
    with pytest.raises(TypeError):
        m.eval(json.loads('{"dt": 0.05, "agents": []}'), np.zeros((1, n, 3)))
    with pytest.raises(ValueError):
        m.eval("not json at all")


def test_gradient_matches_finite_differences():
    m = stlc.load(SPECS / "reach_avoid.stl", agents=2)
    rng = np.random.default_rng(7)
    p = rng.uniform(-1.5, 1.5, size=(2, m.samples, 3))
    v = rng.uniform(-0.5, 0.5, size=(2, m.samples, 3))
    a = rng.uniform(-0.5, 0.5, size=(2, m.samples, 3))
    g = m.gradient(p, v, a, k=10)
    for arr in (g.positions, g.velocities, g.accelerations):
        assert arr.shape == (2, m.samples, 3) and arr.dtype == np.float64
    assert g.smooth_robustness == m.eval(p, v, a, k=10).smooth_robustness
    # The largest entries of the position gradient, by central differences.
    flat = np.argsort(-np.abs(g.positions).ravel())[:8]
    h = 1e-6
    for i in flat:
        idx = np.unravel_index(i, p.shape)
        up, down = p.copy(), p.copy()
        up[idx] += h
        down[idx] -= h
        fd = (m.eval(up, v, a, k=10).smooth_robustness
              - m.eval(down, v, a, k=10).smooth_robustness) / (2 * h)
        assert fd == pytest.approx(g.positions[idx], rel=1e-5, abs=1e-8)
    # Samples past the horizon get a zero gradient, in the caller's shape.
    longer = np.concatenate([p, p[:, :5]], axis=1)
    gl = m.gradient(longer, np.concatenate([v, v[:, :5]], axis=1),
                    np.concatenate([a, a[:, :5]], axis=1), k=10)
    assert gl.positions.shape == (2, m.samples + 5, 3)
    assert np.array_equal(gl.positions[:, : m.samples], g.positions)
    assert not gl.positions[:, m.samples:].any()


def test_no_trajectory_and_odd_inputs_are_errors_not_crashes():
    m = stlc.compile(RTAMT_STYLE)
    n = m.samples
    with pytest.raises(TypeError, match="a trajectory is needed"):
        m.eval(None)
    with pytest.raises(TypeError, match="a trajectory is needed"):
        m.gradient({"positions": None})
    with pytest.raises(ValueError):
        m.eval(np.zeros((1, 0, 3)))
    with pytest.raises(TypeError, match="must hold real numbers"):
        m.eval([[["a", "b", "c"]]])
    with pytest.raises(TypeError, match="must hold real numbers, found an array of dtype complex128"):
        m.eval(np.zeros((1, n, 3), dtype=complex))
    with pytest.raises(ValueError, match="shape"):
        m.eval(42)
    with pytest.raises(ValueError):
        m.eval([[[0, 0, 0]], [[0, 0]]])  # ragged
    with pytest.raises(stlc.TrajectoryError):
        m.eval({"agents": []})
