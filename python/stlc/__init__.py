"""stlc: Signal Temporal Logic missions for UAV fleets, from Python.

Compile a mission, monitor a trajectory, plan trajectories that satisfy it::

    import stlc
    mission = stlc.load("specs/reach_avoid.stl", agents=4)
    plan = mission.plan(seed=1)
    print(plan.robustness, plan.satisfied)
    r = mission.eval(plan.positions, plan.velocities, plan.accelerations)

Every number is computed by the same Rust library as the ``stlc`` command line, so a plan
made here with a seed equals ``stlc plan --seed`` bit for bit.
"""

from ._native import (
    DEFAULT_K,
    CompileError,
    Conjunct,
    Diagnostic,
    Error,
    Gradient,
    Mission,
    Plan,
    PlanError,
    Robustness,
    TrajectoryError,
    __version__,
    compile,
    load,
)

__all__ = [
    "DEFAULT_K",
    "CompileError",
    "Conjunct",
    "Diagnostic",
    "Error",
    "Gradient",
    "Mission",
    "Plan",
    "PlanError",
    "Robustness",
    "TrajectoryError",
    "__version__",
    "compile",
    "load",
]
