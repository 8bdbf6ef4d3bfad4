#!/usr/bin/env python3
"""Model.evaluate from Python against the C++ evaluator, on the same points.

Makes a model of K = 10 components in M = 3 (random QLF-stable A_k, fixed seed), evaluates
1,000,000 points with Model.evaluate and with the C++ evaluator (core/bench/evaluate_points:
LpvDs::Evaluate with one workspace, the loop Model.evaluate runs), each `--repeats` times, checks
that both give the same velocities bit for bit, and prints a table with the best, median and
worst repeat of each. Exits 1 when the worst Python repeat takes more than --bar (1.5) times the
best C++ repeat: the claim is that calling from numpy costs nothing that matters.

    PYTHONPATH=build/release/python python3 python/bench/evaluate_bench.py \
        --evaluator build/release/core/evaluate_points [--points 1000000] [--json]
"""

import argparse
import json
import os
import pathlib
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

import attractor


def make_model(k, m, seed):
    rng = np.random.default_rng(seed)
    priors = np.full(k, 1.0 / k)
    means = 20.0 * rng.standard_normal((k, m))
    covariances, a = [], []
    for _ in range(k):
        r = 3.0 * rng.standard_normal((m, m))
        covariances.append(r @ r.T + 4.0 * np.eye(m))
        w, lower = rng.standard_normal((m, m)), 0.5 * rng.standard_normal((m, m))
        a.append((w - w.T) - rng.uniform(0.5, 2.0) * np.eye(m) - lower @ lower.T)
    return attractor.Model.from_parameters(priors, means, np.array(covariances), np.array(a),
                                           np.zeros(m))


def stats(seconds):
    s = sorted(seconds)
    return {"best": s[0], "median": s[len(s) // 2], "worst": s[-1], "seconds": seconds}


def main():
    root = pathlib.Path(__file__).resolve().parents[2]
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--evaluator", default=str(root / "build/release/core/evaluate_points"))
    parser.add_argument("--points", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--bar", type=float, default=1.5)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()

    model = make_model(10, 3, seed=7)
    points = np.random.default_rng(3).normal(0.0, 20.0, size=(args.points, model.M))
    with tempfile.TemporaryDirectory() as folder:
        folder = pathlib.Path(folder)
        model.save(folder / "model.pb")
        points.tofile(folder / "points.f64")
        run = subprocess.run([args.evaluator, "--model", folder / "model.pb", "--points",
                              folder / "points.f64", "--repeats", str(args.repeats), "--out",
                              folder / "velocities.f64"], capture_output=True, text=True,
                             check=True)
        cpp = json.loads(run.stdout)
        reference = np.fromfile(folder / "velocities.f64").reshape(points.shape)

    seconds, velocities = [], None
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        velocities = model.evaluate(points)
        seconds.append(time.perf_counter() - t0)
    same = bool(np.array_equal(velocities, reference))
    py = stats(seconds)
    worst_ratio = py["worst"] / cpp["best"]
    result = {
        "benchmark": "python_evaluate",
        "machine": f"{platform.node()}: {os.cpu_count()} cores, {platform.processor() or platform.machine()}",
        "K": model.K, "M": model.M, "points": args.points, "repeats": args.repeats,
        "python": py, "cpp": {k: cpp[k] for k in ("best", "median", "worst", "seconds")},
        "median_ratio": py["median"] / cpp["median"], "worst_ratio": worst_ratio,
        "bar": args.bar, "same_velocities": same,
        "ok": same and worst_ratio <= args.bar,
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(f"evaluate of {args.points:,} points, K = {model.K}, M = {model.M} "
              f"({args.repeats} repeats; {result['machine']})")
        print(f"{'':10} {'best s':>9} {'median s':>9} {'worst s':>9} {'ns/point':>9}")
        for name, s in (("C++", cpp), ("Python", py)):
            print(f"{name:10} {s['best']:9.4f} {s['median']:9.4f} {s['worst']:9.4f} "
                  f"{1e9 * s['median'] / args.points:9.1f}")
        print(f"Python / C++: median {result['median_ratio']:.3f}, worst (worst Python / best "
              f"C++) {worst_ratio:.3f} (bar {args.bar}); velocities identical: {same}")
    if not result["ok"]:
        print("evaluate_bench: FAILED: " + ("the velocities differ from the C++ evaluator's"
              if not same else f"worst ratio {worst_ratio:.3f} > {args.bar}"), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
