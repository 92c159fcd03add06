"""Compare stlc's plans with the centralized Fly-by-Logic reference (CasADi + IPOPT) on the
same start positions (issue 13; docs/performance.md).

    stlc bench paper --solver fbdl --threads 1 --out results.json
    python benches/fbl_compare.py results.json --fbl-python ../fbl-venv/bin/python \
        --fbl ../shared/peers/fbl_casadi/fbl.py --out compare.json

For every reach_avoid and reach_avoid_until instance of `results.json` (stlc bench's runs,
with their starts), the reference is run on exactly those starts (`fbl.py --starts
--workspace-samples`), and a table per study and solver is printed: mean exact robustness and
T_term of both, and on how many instances stlc's robustness is at least the reference's.

    python benches/fbl_compare.py results.json --reference benches/reference_2026-12-18.json

compares with a saved reference run instead (the reference's robustness does not depend on
the machine; its starts are those of `stlc bench` seeds 1-20, so results.json must be a
bench run from seed 1).
"""

import argparse
import collections
import json
import os
import subprocess
import sys
import tempfile

SCENARIOS = {"reach_avoid": "reach_avoid", "reach_avoid_until": "reach_avoid_until"}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", help="stlc bench --out JSON")
    ap.add_argument("--fbl-python", help="the Python that has casadi")
    ap.add_argument("--fbl", help="path of fbl.py")
    ap.add_argument("--reference", help="a saved reference run (see the module doc)")
    ap.add_argument("--out", help="write every pair of runs here")
    args = ap.parse_args()

    bench = json.load(open(args.results))
    groups = collections.defaultdict(list)
    for r in bench["runs"]:
        if r["study"] in SCENARIOS:
            groups[(r["study"], r["agents"])].append(r)
    reference = {}
    if args.reference:
        for r in json.load(open(args.reference))["runs"]:
            reference[(r["study"], r["agents"], r["seed"])] = {
                "rho_exact_final": r["robustness"], "T_term": r["t_term_s"],
                "status": r["status"]}
        groups = {}
    elif not (args.fbl_python and args.fbl):
        ap.error("give --fbl-python and --fbl, or --reference")
    all_groups = collections.defaultdict(list)
    for r in bench["runs"]:
        if r["study"] in SCENARIOS:
            all_groups[(r["study"], r["agents"])].append(r)
    with tempfile.TemporaryDirectory() as d:
        for (study, agents), runs in sorted(groups.items()):
            seeds = sorted({r["seed"] for r in runs})
            starts = {r["seed"]: r["starts"] for r in runs}
            inst = {
                "scenario": SCENARIOS[study],
                "seed": 0,
                "runs": [{"run": i, "starts": starts[s]} for i, s in enumerate(seeds)],
            }
            ipath = os.path.join(d, f"{study}_{agents}.json")
            opath = os.path.join(d, f"{study}_{agents}_out.json")
            with open(ipath, "w") as f:
                json.dump(inst, f)
            print(f"reference: {study} D={agents}, {len(seeds)} instances ...", file=sys.stderr)
            subprocess.run(
                [args.fbl_python, args.fbl, "--scenario", SCENARIOS[study], "--agents",
                 str(agents), "--starts", ipath, "--workspace-samples", "--out", opath,
                 "--quiet"],
                check=True,
            )
            out = json.load(open(opath))
            for i, s in enumerate(seeds):
                rec = next(x for x in out["runs"] if x["run"] == i)
                reference[(study, agents, s)] = rec
    pairs = []
    rows = collections.defaultdict(list)
    for (study, agents), runs in sorted(all_groups.items()):
        for r in runs:
            ref = reference[(study, agents, r["seed"])]
            pair = {
                "study": study, "agents": agents, "seed": r["seed"], "solver": r["solver"],
                "stlc_robustness": r["robustness"], "stlc_t_term_s": r["t_term_s"],
                "ref_robustness": ref["rho_exact_final"], "ref_t_term_s": ref["T_term"],
                "ref_status": ref.get("status"),
            }
            pairs.append(pair)
            rows[(study, agents, r["solver"])].append(pair)
    print("| study | D | stlc solver | stlc ρ | reference ρ | stlc T_term (s) | reference T_term (s) | stlc ≥ reference |")
    print("|---|---|---|---|---|---|---|---|")
    for (study, agents, solver), ps in sorted(rows.items()):
        n = len(ps)
        mean = lambda k: sum(p[k] for p in ps) / n
        ge = sum(1 for p in ps if p["stlc_robustness"] >= p["ref_robustness"] - 1e-9)
        print(f"| {study} | {agents} | {solver} | {mean('stlc_robustness'):.3f} | "
              f"{mean('ref_robustness'):.3f} | {mean('stlc_t_term_s'):.2f} | "
              f"{mean('ref_t_term_s'):.2f} | {ge}/{n} |")
    if args.out:
        with open(args.out, "w") as f:
            json.dump({"pairs": pairs}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
