"""Type stubs of stlc: Signal Temporal Logic missions for UAV fleets, from Python."""

from os import PathLike
from typing import Any, Callable, Literal, Mapping, Optional, Union

import numpy as np
import numpy.typing as npt

__version__: str
DEFAULT_K: float

ArrayLike = npt.ArrayLike
Trajectory = Union[ArrayLike, Mapping[str, Any], str, "Plan"]

class Error(ValueError):
    """Base class of stlc's errors."""

    diagnostics: list[Diagnostic]

class CompileError(Error):
    """The mission source was rejected; `str()` is what `stlc check` prints."""

class TrajectoryError(Error):
    """A trajectory cannot be evaluated for the mission."""

class PlanError(Error):
    """A plan cannot be made (a setting out of range, an infeasible start)."""

class Diagnostic:
    """One problem found in a mission, a trajectory or a plan request."""

    code: str
    severity: Literal["error", "warning"]
    message: str
    line: Optional[int]
    column: Optional[int]
    label: Optional[str]
    help: Optional[str]
    notes: list[str]

class Conjunct:
    """A conjunct of the mission's top level at its lowest."""

    text: str
    value: float
    time: float
    sample: int
    agents: list[str]

class Robustness:
    """The robustness of a trajectory."""

    robustness: float
    smooth_robustness: float
    delta: float
    satisfied: bool
    k: float
    lowest: Optional[Conjunct]
    lowest_conjuncts: list[Conjunct]

class Gradient:
    """The smooth robustness and its gradient, arrays of shape (agents, samples, 3)."""

    smooth_robustness: float
    k: float
    @property
    def positions(self) -> npt.NDArray[np.float64]: ...
    @property
    def velocities(self) -> npt.NDArray[np.float64]: ...
    @property
    def accelerations(self) -> npt.NDArray[np.float64]: ...

class Plan:
    """A plan: what `stlc plan --out` writes, as an object."""

    @staticmethod
    def from_json(text: str) -> Plan: ...
    def to_json(self) -> str: ...
    @property
    def robustness(self) -> Optional[float]: ...
    @property
    def smooth_robustness(self) -> Optional[float]: ...
    @property
    def satisfied(self) -> Optional[bool]: ...
    @property
    def iterations(self) -> Optional[int]: ...
    @property
    def t_sat(self) -> Optional[float]: ...
    @property
    def t_term(self) -> Optional[float]: ...
    @property
    def agents(self) -> list[str]: ...
    @property
    def solver(self) -> Optional[str]: ...
    @property
    def stop(self) -> Optional[str]: ...
    @property
    def complete(self) -> bool: ...
    @property
    def seed(self) -> Optional[int]: ...
    @property
    def k(self) -> Optional[float]: ...
    @property
    def delta(self) -> Optional[float]: ...
    @property
    def dt(self) -> float: ...
    @property
    def tau(self) -> Optional[float]: ...
    @property
    def best_iteration(self) -> Optional[int]: ...
    @property
    def waypoints(self) -> Optional[npt.NDArray[np.float64]]: ...
    @property
    def positions(self) -> Optional[npt.NDArray[np.float64]]: ...
    @property
    def velocities(self) -> Optional[npt.NDArray[np.float64]]: ...
    @property
    def accelerations(self) -> Optional[npt.NDArray[np.float64]]: ...
    @property
    def starts(self) -> Optional[npt.NDArray[np.float64]]: ...
    @property
    def history(self) -> list[dict[str, float]]: ...
    @property
    def phases(self) -> list[dict[str, Any]]: ...
    @property
    def lowest(self) -> Optional[list[dict[str, Any]]]: ...

class Mission:
    """A checked mission, ready to evaluate trajectories and plan."""

    @property
    def agents(self) -> list[str]: ...
    @property
    def horizon(self) -> float: ...
    @property
    def segments(self) -> int: ...
    @property
    def samples(self) -> int: ...
    @property
    def dt(self) -> float: ...
    @property
    def tau(self) -> float: ...
    @property
    def k(self) -> float: ...
    @property
    def seed(self) -> Optional[int]: ...
    @property
    def workspace(self) -> Optional[tuple[list[float], list[float]]]: ...
    @property
    def regions(self) -> list[dict[str, Any]]: ...
    @property
    def warnings(self) -> list[Diagnostic]: ...
    @property
    def source(self) -> str: ...
    @property
    def path(self) -> str: ...
    def dump_ir(
        self, *, k: Optional[float] = None, smoothing: Literal["lse", "under"] = "lse"
    ) -> str: ...
    def eval(
        self,
        trajectory: Trajectory,
        velocities: Optional[ArrayLike] = None,
        accelerations: Optional[ArrayLike] = None,
        *,
        k: Optional[float] = None,
        smoothing: Literal["lse", "under"] = "lse",
    ) -> Robustness: ...
    def gradient(
        self,
        trajectory: Trajectory,
        velocities: Optional[ArrayLike] = None,
        accelerations: Optional[ArrayLike] = None,
        *,
        k: Optional[float] = None,
        smoothing: Literal["lse", "under"] = "lse",
    ) -> Gradient: ...
    def plan(
        self,
        *,
        seed: Optional[int] = None,
        solver: Literal["fbdl", "centralized"] = "fbdl",
        starts: Optional[ArrayLike] = None,
        threads: Optional[int] = None,
        progress: Optional[Callable[[int, float], Optional[bool]]] = None,
        max_iter: Optional[int] = None,
        patience: int = 150,
        threshold: float = 1e-4,
        alpha: float = 0.01,
        restarts: int = 20,
        improve: int = 4,
        finish: int = 30,
        k_steps: int = 1,
        polish: Union[Literal["never", "unsatisfied", "always"], bool] = "unsatisfied",
        central: Literal["spg", "sqp"] = "spg",
        budget: int = 10000,
        projection: Literal["active-set", "clarabel"] = "active-set",
        gamma: Optional[float] = None,
        k: Optional[float] = None,
        smoothing: Literal["lse", "under"] = "lse",
        groups: Optional[int] = None,
        block: int = 1,
        time_budget: Optional[float] = None,
    ) -> Plan: ...

def compile(
    source: str, *, agents: Optional[int] = None, path: str = "<string>"
) -> Mission: ...
def load(path: Union[str, PathLike[str]], *, agents: Optional[int] = None) -> Mission: ...
