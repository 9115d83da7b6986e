#!/usr/bin/python3
"""Learning curve of one or more `mcil run` directories: the live evaluator's Multi-18 success
(each published parameter version it evaluated, with its 95% Wilson interval) against the
learner's wall minutes at that step (from <dir>/ckpt/metrics.tsv), drawn with matplotlib.

    /usr/bin/python3 evaluator/plot_curve.py --out docs/curve.png runs/a:"batch 32" runs/b:"batch 64"

Each argument is DIR or DIR:LABEL. Needs python3-matplotlib (deploy/install-deps.sh).
"""
import argparse
import csv
import json
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def wilson95(k, n):
    if n == 0:
        return 0.0, 1.0
    z = 1.959963984540054
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, mid - half), min(1.0, mid + half)


def minutes_at_steps(metrics_path):
    """step -> wall minutes since the learner started, from metrics.tsv's `seconds` column."""
    out = {}
    with open(metrics_path, newline="") as f:
        for row in csv.DictReader(f, delimiter="\t"):
            try:
                out[int(row["step"])] = float(row["seconds"]) / 60.0
            except (KeyError, ValueError):
                continue
    if not out:
        raise SystemExit(f"{metrics_path}: no step/seconds rows")
    return out


def live_success(results_path):
    """param_step -> (successes, episodes) of the Multi-18 episodes evaluated live."""
    per_step = {}
    with open(results_path) as f:
        for no, line in enumerate(f, 1):
            line = line.strip()
            if not line:
                continue
            try:
                r = json.loads(line)
            except json.JSONDecodeError as e:
                raise SystemExit(f"{results_path}:{no}: not JSON: {e}")
            if r.get("lost") or r.get("kind") != "multi":
                continue
            k, n = per_step.get(r["param_step"], (0, 0))
            per_step[r["param_step"]] = (k + bool(r["success"][0]), n + 1)
    return per_step


def curve(run_dir):
    minutes = minutes_at_steps(os.path.join(run_dir, "ckpt", "metrics.tsv"))
    steps = sorted(minutes)
    points = []
    for step, (k, n) in sorted(live_success(os.path.join(run_dir, "live-results.jsonl")).items()):
        # the metrics row at or just after the published step (rows every 50 steps)
        at = next((s for s in steps if s >= step), steps[-1])
        lo, hi = wilson95(k, n)
        points.append((minutes[at], k / n, lo, hi, n))
    return points


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", help="run directory, or DIR:LABEL")
    ap.add_argument("--out", required=True, help="PNG to write")
    ap.add_argument("--title", default="Multi-18 success during training (live evaluator)")
    a = ap.parse_args()
    fig, ax = plt.subplots(figsize=(7.5, 4.5), dpi=110)
    for spec in a.runs:
        run_dir, _, label = spec.partition(":")
        pts = curve(run_dir)
        if not pts:
            sys.exit(f"{run_dir}: no live Multi-18 results")
        x = [p[0] for p in pts]
        line, = ax.plot(x, [100 * p[1] for p in pts], marker="o", ms=3,
                        label=f"{label or run_dir} ({pts[0][4]} episodes a point)")
        ax.fill_between(x, [100 * p[2] for p in pts], [100 * p[3] for p in pts], color=line.get_color(), alpha=0.15)
    ax.set_xlabel("training wall time (minutes)")
    ax.set_ylabel("Multi-18 success (%)")
    ax.set_ylim(0, 100)
    ax.set_xlim(left=0)
    ax.grid(True, alpha=0.3)
    ax.set_title(a.title)
    ax.legend(loc="upper left", fontsize=8)
    fig.text(0.99, 0.01, "shaded: 95% Wilson interval of each round", ha="right", fontsize=7, color="gray")
    fig.tight_layout()
    fig.savefig(a.out)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
