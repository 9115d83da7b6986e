#!/usr/bin/python3
"""evaluator/plot_curve.py on a small synthetic run directory: the PNG is written, the live
successes are matched to the learner's wall minutes, and a damaged results line is an error
naming the file and line."""
import json
import os
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
SCRIPT = os.path.join(HERE, "..", "..", "evaluator", "plot_curve.py")
sys.path.insert(0, os.path.dirname(SCRIPT))
import plot_curve  # noqa: E402


def make_run(d, bad_line=False):
    os.makedirs(os.path.join(d, "ckpt"))
    with open(os.path.join(d, "ckpt", "metrics.tsv"), "w") as f:
        f.write("step\tloss\tseconds\n")
        for step in range(50, 4001, 50):
            f.write(f"{step}\t20.0\t{step * 0.12:.1f}\n")  # 500 steps a minute
    with open(os.path.join(d, "live-results.jsonl"), "w") as f:
        for step, ok in ((100, 1), (2100, 9), (4000, 20)):
            for i in range(36):
                f.write(json.dumps({"format": 1, "kind": "multi", "param_step": step, "episode": i,
                                    "success": [i < ok], "tasks": ["push_red"]}) + "\n")
        f.write(json.dumps({"format": 1, "lost": True, "kind": "multi", "param_step": 4000, "episode": 99}) + "\n")
        if bad_line:
            f.write("{not json\n")


def main():
    with tempfile.TemporaryDirectory() as d:
        run = os.path.join(d, "run")
        make_run(run)
        pts = plot_curve.curve(run)
        assert [round(p[0], 2) for p in pts] == [0.2, 4.2, 8.0], pts  # minutes at steps 100, 2100, 4000
        assert [p[4] for p in pts] == [36, 36, 36], pts               # the lost episode is left out
        assert abs(pts[2][1] - 20 / 36) < 1e-12 and pts[2][2] < pts[2][1] < pts[2][3], pts
        out = os.path.join(d, "curve.png")
        r = subprocess.run(["/usr/bin/python3", SCRIPT, "--out", out, run + ":test run"], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        with open(out, "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"
        assert os.path.getsize(out) > 10000, os.path.getsize(out)
        bad = os.path.join(d, "bad")
        make_run(bad, bad_line=True)
        r = subprocess.run(["/usr/bin/python3", SCRIPT, "--out", os.path.join(d, "x.png"), bad], capture_output=True,
                           text=True)
        assert r.returncode != 0 and "live-results.jsonl:110: not JSON" in r.stderr, r.stderr
    print("plot_curve_test: 1 passed, 0 failed")


if __name__ == "__main__":
    main()
