"""Benchmark of issue "import stlc" (docs/performance.md): Mission.eval on a 200,000-sample
two-agent trace from numpy arrays, against the same evaluation inside the library.

Run with a release build of the package (`pip install ./python`, or
`maturin develop --release`):  python python/bench/eval_200k.py
"""

import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

import stlc

HEADER = """
region U = box([1, -1, 0], [2, 1, 2]);
region G = box([-2, -2, 0.5], [-1, 2, 1.5]);
agent a { start = [0, 0, 1]; }
agent b { start = [0, 0.5, 1]; }
planner { dt = 1ms; tau = 10s; }
"""

MISSIONS = {
    "one windowed operator": "mission always[0, 200s] !(a in U);",
    "two-agent reach-avoid": (
        "mission always[0, 200s] !(a in U) && always[0, 200s] !(b in U)"
        " && always[0, 200s] dist_inf(a, b) >= 0.2"
        " && eventually[0, 200s] (a in G) && eventually[0, 200s] (b in G);"
    ),
}


def trace(samples):
    """Two agents circling (-0.5, 0, 1), 0.5 m apart, outside U, each through G every 50 s:
    positions, velocities, accelerations."""
    t = np.arange(samples) * 1e-3
    w = 2 * np.pi / 50.0
    p = np.empty((2, samples, 3))
    v = np.empty_like(p)
    a = np.empty_like(p)
    for i, r in enumerate((0.6, 1.1)):
        p[i] = np.stack([-0.5 - r * np.cos(w * t), r * np.sin(w * t), 1 + 0 * t], axis=-1)
        v[i] = np.stack([r * w * np.sin(w * t), r * w * np.cos(w * t), 0 * t], axis=-1)
        a[i] = np.stack([r * w * w * np.cos(w * t), -r * w * w * np.sin(w * t), 0 * t], axis=-1)
    return p, v, a


def best_of(f, n=5):
    best = float("inf")
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t0)
    return best


def main():
    stlc_bin = os.environ.get("STLC_BIN")
    for name, formula in MISSIONS.items():
        m = stlc.compile(HEADER + formula)
        assert m.samples == 200_001, m.samples
        p, v, a = trace(m.samples)
        r = m.eval(p, v, a)
        py = best_of(lambda: m.eval(p, v, a))
        lib = m._library_eval_seconds(p, v, a, repeats=5)
        print(f"{name}: {m.samples} samples x 2 agents, robustness {r.robustness:.6f}")
        print(f"  Mission.eval from numpy   {py * 1e3:8.1f} ms")
        print(f"  in the library            {lib * 1e3:8.1f} ms   (ratio {py / lib:.2f})")
        if stlc_bin:
            with tempfile.TemporaryDirectory() as d:
                spec = os.path.join(d, "m.stl")
                traj = os.path.join(d, "t.json")
                with open(spec, "w") as f:
                    f.write(HEADER + formula)
                doc = {"dt": 1e-3, "agents": [
                    {"name": n, "p": p[i].tolist(), "v": v[i].tolist(), "a": a[i].tolist()}
                    for i, n in enumerate(m.agents)]}
                with open(traj, "w") as f:
                    json.dump(doc, f)
                cli = best_of(lambda: subprocess.run(
                    [stlc_bin, "eval", spec, traj, "--json"], check=False,
                    capture_output=True), n=3)
                print(f"  stlc eval (JSON file)     {cli * 1e3:8.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
