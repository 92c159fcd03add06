"""Shared fixtures: the repository, the `stlc` command line to compare against."""

import json
import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
SPECS = ROOT / "specs"


def _cli() -> pathlib.Path:
    """The CLI binary: $STLC_BIN, else the repository's debug build (built if missing)."""
    given = os.environ.get("STLC_BIN")
    if given:
        return pathlib.Path(given)
    path = ROOT / "target" / "debug" / "stlc"
    if not path.exists():
        subprocess.run(["cargo", "build", "--quiet"], cwd=ROOT, check=True)
    return path


@pytest.fixture(scope="session")
def cli():
    """Runs `stlc ARGS...`; returns the CompletedProcess (text)."""
    exe = _cli()

    def run(*args, check=False):
        return subprocess.run(
            [str(exe), *map(str, args)], capture_output=True, text=True, check=check, cwd=ROOT
        )

    return run


@pytest.fixture(scope="session")
def cli_plan(cli, tmp_path_factory):
    """Plans with the CLI and returns its plan.json as a dict (cached per argument list)."""
    cache = {}
    out = tmp_path_factory.mktemp("cli-plans")

    def plan(*args):
        if args not in cache:
            path = out / f"plan{len(cache)}.json"
            r = cli("plan", *args, "--out", path, "--no-progress")
            assert r.returncode in (0, 3), r.stderr
            cache[args] = json.loads(path.read_text())
        return cache[args]

    return plan


TIMINGS = {"history", "phases", "t_sat_s", "t_term_s"}


def without_timings(doc: dict) -> dict:
    """A plan.json without what depends on the clock (history and phase times)."""
    out = {k: v for k, v in doc.items() if k not in TIMINGS}
    out["history"] = [{k: v for k, v in h.items() if k != "time_s"} for h in doc["history"]]
    out["phases"] = [{k: v for k, v in p.items() if k != "time_s"} for p in doc["phases"]]
    out["satisfied_in_time"] = doc["t_sat_s"] is not None
    return out
