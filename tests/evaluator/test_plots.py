"""pytest file of evaluator/plots.py (the charts), run by ctest as evaluator_plots:
    /usr/bin/python3 -m pytest -q tests/evaluator/test_plots.py
The data each chart plots is checked against numbers worked out here independently (a Wilson
interval as the root of its quadratic, counts by hand); the PNGs are checked by their header; bad
inputs must fail with a message naming the file (and line) and a non-zero exit status."""
import gzip
import json
import pathlib
import struct
import subprocess
import sys

import numpy as np
import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
SCRIPT = REPO / "evaluator" / "plots.py"
sys.dont_write_bytecode = True  # no __pycache__ in the source tree
sys.path.insert(0, str(SCRIPT.parent))
import plots  # noqa: E402

Z = 1.959963984540054


def wilson_by_quadratic(k, n):
    """the 95% Wilson interval as the two roots p of (k/n - p)^2 = Z^2 p (1 - p) / n."""
    ph = k / n
    a = 1 + Z * Z / n
    b = -(2 * ph + Z * Z / n)
    c = ph * ph
    return tuple(sorted(np.roots([a, b, c]).real))


def episode(task, ok, step=0, iset="test", **extra):
    return {"format": 1, "kind": "multi", "method": "lang", "param_step": step, "param_version": "ck",
            "tasks": [task], "success": [ok], "instruction_set": iset, **extra}


def chain(oks, protocol="paper", step=0):
    r = {"format": 1, "kind": "chain", "method": "lang", "param_step": step, "param_version": "ck",
         "tasks": ["open_drawer", "push_red", "close_drawer", "knock"][:len(oks)], "success": oks,
         "instruction_set": "test"}
    if protocol:
        r["chain_protocol"] = protocol
    return r


def write_jsonl(path, records, tail=""):
    text = "".join(json.dumps(r) + "\n" for r in records) + tail
    if str(path).endswith(".gz"):
        with gzip.open(path, "wt") as f:
            f.write(text)
    else:
        path.write_text(text)
    return path


def small_results():
    """open_drawer 8/10 and push_red 1/4 with the test set, open_drawer 5/10 with people's,
    Chain-2 sequences scoring 1/2 and 2/2, one lost episode, one chain of the continue protocol."""
    recs = [episode("open_drawer", i < 8) for i in range(10)]
    recs += [episode("push_red", i < 1) for i in range(4)]
    recs += [episode("open_drawer", i < 5, iset="people") for i in range(10)]
    recs += [chain([True, False]), chain([True, True]), chain([True, True], protocol="continue")]
    recs.append({"format": 1, "lost": True, "episode": 99, "param_step": 0})
    return recs


def run_script(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True, timeout=120)


def png_size(path):
    data = pathlib.Path(path).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


# ---- the numbers plotted ----

def test_wilson_equals_the_quadratic_roots_and_mcils_reference_values():
    for k, n in [(8, 10), (1, 4), (9, 14), (0, 20), (50, 50), (679, 900), (3, 7)]:
        lo, hi = plots.wilson95(k, n)
        qlo, qhi = wilson_by_quadratic(k, n)
        assert lo == pytest.approx(max(0.0, qlo), abs=1e-9) and hi == pytest.approx(min(1.0, qhi), abs=1e-9), (k, n)
    # the values tests/evaluator/evaluator_test.cc checks for mcil's own wilson95
    assert plots.wilson95(8, 10) == pytest.approx((0.4902, 0.9433), abs=5e-4)
    assert plots.wilson95(0, 20)[1] == pytest.approx(0.1611, abs=5e-4)
    assert plots.wilson95(50, 50)[0] == pytest.approx(0.9287, abs=5e-4)
    assert plots.wilson95(0, 0) == (0.0, 1.0)


def test_task_rates_per_instruction_set_with_wilson_intervals(tmp_path):
    eps = plots.read_results(str(write_jsonl(tmp_path / "r.jsonl", small_results())))
    assert len(eps) == 27  # the lost episode is left out
    rates = plots.task_rates(eps)
    assert list(rates) == ["test", "people"]
    assert [(r.name, r.ok, r.n) for r in rates["test"]] == [("open_drawer", 8, 10), ("push_red", 1, 4)]
    assert [(r.name, r.ok, r.n) for r in rates["people"]] == [("open_drawer", 5, 10)]
    od, pr = rates["test"]
    assert od.rate == 0.8 and pr.rate == 0.25
    assert (od.lo, od.hi) == pytest.approx(wilson_by_quadratic(8, 10), abs=1e-9)
    assert (pr.lo, pr.hi) == pytest.approx(wilson_by_quadratic(1, 4), abs=1e-9)
    mean = plots.multi18_mean(rates["test"])
    assert mean.rate == pytest.approx((0.8 + 0.25) / 2)  # the mean over tasks, as mcil results prints it
    assert (mean.ok, mean.n) == (9, 14) and (mean.lo, mean.hi) == pytest.approx(wilson_by_quadratic(9, 14), abs=1e-9)


def test_tasks_come_in_the_papers_order():
    eps = [episode(t, True) for t in ("sweep_right", "open_sliding", "knock", "made_up_task")]
    assert [r.name for r in plots.task_rates(eps)["test"]] == ["open_sliding", "knock", "sweep_right", "made_up_task"]


def test_chain_rates_score_stages_and_leave_out_the_continue_protocol(tmp_path, capsys):
    eps = plots.read_results(str(write_jsonl(tmp_path / "r.jsonl", small_results())))
    (c2,) = plots.chain_rates_from_episodes(eps)
    assert (c2.name, c2.ok, c2.n, c2.rate) == ("Chain-2", 3, 4, 0.75)
    assert 0.5 <= c2.lo <= 0.75 <= c2.hi <= 1.0
    assert "1 chain episodes not by the paper's protocol left out" in capsys.readouterr().err
    # bootstrap of a constant is that constant; it is repeatable
    assert plots.bootstrap95([0.5, 0.5, 0.5]) == (0.5, 0.5)
    x = [0, 1, 0, 1, 1, 0, 1, 1]
    assert plots.bootstrap95(x) == plots.bootstrap95(x) and plots.bootstrap95(x)[0] < 0.625 < plots.bootstrap95(x)[1]


def test_chain_rates_of_a_summary_are_its_own_numbers():
    summary = json.loads((REPO / "docs" / "runs" / "st36" / "results.summary.json").read_text())
    rows = {r["name"]: r for r in summary["rows"]}
    rates = plots.chain_rates(str(REPO / "docs" / "runs" / "st36"))  # the run directory: its summary
    assert [r.name for r in rates] == ["Chain-2", "Chain-3", "Chain-4"]
    for r in rates:
        assert (r.ok, r.n, r.rate) == (rows[r.name]["ok"], rows[r.name]["n"], rows[r.name]["rate"])
        assert [r.lo, r.hi] == rows[r.name]["interval95"]


def make_run(d, bad_line=False):
    """a run directory: metrics every 50 steps (500 steps a minute), live Multi-18 rounds at
    steps 100, 2100 and 4000 (36 episodes each: 1, 9, 20 successes) and one lost episode."""
    (d / "ckpt").mkdir(parents=True)
    rows = "".join(f"{s}\t{20 - s / 1000:.3f}\t{s * 0.12:.1f}\n" for s in range(50, 4001, 50))
    (d / "ckpt" / "metrics.tsv").write_text("step\tloss\tseconds\n" + rows)
    recs = [episode("push_red", i < ok, step=s) for s, ok in ((100, 1), (2100, 9), (4000, 20)) for i in range(36)]
    recs.append({"format": 1, "lost": True, "kind": "multi", "param_step": 4000})
    write_jsonl(d / "live-results.jsonl", recs, tail="{not json\n" if bad_line else "")
    return d


def test_learning_curve_points_and_wall_minutes(tmp_path):
    points, metrics = plots.run_curves(str(make_run(tmp_path / "run")))
    assert [(p.step, p.ok, p.n) for p in points] == [(100, 1, 36), (2100, 9, 36), (4000, 20, 36)]
    assert (points[2].lo, points[2].hi) == pytest.approx(wilson_by_quadratic(20, 36), abs=1e-9)
    assert [round(plots.minutes_at(metrics, p.step), 2) for p in points] == [0.2, 4.2, 8.0]
    assert len(metrics) == 80 and metrics[0] == {"step": 50, "loss": 19.95, "seconds": 6.0}


def test_labels_default_to_the_run_name():
    st36 = str(REPO / "docs" / "runs" / "st36")
    assert plots.split_label(st36) == (st36, "st36")
    assert plots.split_label(st36 + "/results.jsonl.gz") == (st36 + "/results.jsonl.gz", "st36")
    assert plots.split_label(st36 + ":seed 1") == (st36, "seed 1")
    assert plots.split_label("no/such:dir:with label") == ("no/such:dir", "with label")


def test_checkpoints_at_one_step_are_told_apart_by_index_method_and_start_scheme(tmp_path, capsys):
    """an --append of `--method scripted` and an untrained checkpoint (both param_step 0), then the
    lang checkpoint again from after_task starts: three checkpoints, numbered in file order as
    `mcil results` numbers its tables (lost lines count: they name their checkpoint too)."""
    scripted = [dict(episode("push_red", True), method="scripted", param_version="scripted") for _ in range(3)]
    lost = {"format": 1, "lost": True, "kind": "multi", "method": "lang", "param_step": 0, "param_version": "ck",
            "tasks": ["push_red"]}
    untrained = [episode("push_red", i < 1) for i in range(4)]
    after = [episode("push_red", False, starts="after_task") for _ in range(2)]
    f = write_jsonl(tmp_path / "appended.jsonl", scripted + [lost] + untrained + after)
    eps = plots.read_results(str(f))
    assert [r["_version"] for r in eps] == [0] * 3 + [1] * 4 + [2] * 2
    assert {r["starts"] for r in eps} == {"neutral", "after_task"}
    with pytest.raises(plots.InputError, match=r"3 checkpoints at param_step 0 \(0: scripted scripted; 1: lang ck; "
                                               r"2: lang ck, starts after_task\); pick one with --version"):
        plots.one_checkpoint(eps, str(f))
    assert [r["success"][0] for r in plots.one_checkpoint(eps, str(f), version=1)] == [True, False, False, False]
    assert len(plots.one_checkpoint(eps, str(f), method="scripted")) == 3
    assert len(plots.one_checkpoint(eps, str(f), step=0, version=2, method="lang")) == 2
    with pytest.raises(plots.InputError, match="no episodes of method scripted in checkpoint 1"):
        plots.one_checkpoint(eps, str(f), version=1, method="scripted")
    with pytest.raises(plots.InputError, match="no episodes of param_step 5 in checkpoint 1"):
        plots.one_checkpoint(eps, str(f), step=5, version=1)
    with pytest.raises(plots.InputError, match="no episodes of checkpoint 3"):
        plots.one_checkpoint(eps, str(f), version=3)
    out = tmp_path / "-starts.png"  # the form `mcil results --png` passes: --out=PATH, then "--"
    r = run_script("tasks", f"--out={out}", "--version=2", "--step=0", "--method=lang", "--", f)
    assert r.returncode == 0, r.stderr
    assert png_size(out) == (600, 820)
    r = run_script("tasks", "--out", tmp_path / "x.png", f)
    assert r.returncode == 1 and "pick one with --version I" in r.stderr, r.stderr
    bad = write_jsonl(tmp_path / "bad-starts.jsonl", [episode("push_red", True, starts="demo")])
    r = run_script("tasks", "--out", tmp_path / "x.png", bad)
    assert r.returncode == 1 and f"{bad}:1: \"starts\" must be one of neutral, after_task" in r.stderr, r.stderr


# ---- the pictures ----

def test_tasks_png_of_one_and_of_two_runs(tmp_path):
    res = write_jsonl(tmp_path / "r.jsonl.gz", small_results())  # gzipped, as docs/runs keeps them
    out = tmp_path / "tasks.png"
    r = run_script("tasks", "--out", out, res)
    assert r.returncode == 0, r.stderr
    assert f"wrote {out}" in r.stdout
    assert png_size(out) == (600, 820)  # one panel
    r = run_script("tasks", "--out", out, "--size", "1000x700", f"{res}:seed 1", f"{res}:seed 2")
    assert r.returncode == 0, r.stderr
    assert png_size(out) == (1000, 700)


def test_chains_png_of_several_runs(tmp_path):
    out = tmp_path / "chains.png"
    res = write_jsonl(tmp_path / "r.jsonl", small_results())
    r = run_script("chains", "--out", out, REPO / "docs" / "runs" / "st36", f"{REPO}/docs/runs/s36-2:seed 2", res)
    assert r.returncode == 0, r.stderr
    assert png_size(out) == (720, 460)


def test_curve_png_against_steps_and_minutes(tmp_path):
    run = make_run(tmp_path / "run")
    for x in ("steps", "minutes"):
        out = tmp_path / f"curve-{x}.png"
        r = run_script("curve", "--out", out, "--x", x, f"{run}:test run", REPO / "docs" / "runs" / "st36")
        assert r.returncode == 0, r.stderr
        assert png_size(out) == (820, 620)


def test_minutes_pass_over_metrics_rows_without_seconds(tmp_path):
    """a later metrics.tsv row with an empty seconds field (a resumed learner's, say): left out of
    the minutes axis with a warning, not a TypeError."""
    run = make_run(tmp_path / "run")
    with open(run / "ckpt" / "metrics.tsv", "a") as f:
        f.write("4050\t15.950\t\n4100\t15.900\t492.0\n")
    points, metrics = plots.run_curves(str(run))
    assert metrics[-2]["seconds"] is None
    assert round(plots.minutes_at(metrics, 4050), 2) == 8.2  # the next row with seconds
    out = tmp_path / "curve.png"
    r = run_script("curve", "--out", out, "--x", "minutes", run)
    assert r.returncode == 0, r.stderr
    assert "1 metrics.tsv rows without seconds left out of the minutes axis" in r.stderr, r.stderr
    assert png_size(out) == (820, 620)
    assert run_script("curve", "--out", out, "--x", "steps", run).returncode == 0


# ---- bad inputs: a clear message and a non-zero exit status ----

@pytest.mark.parametrize("content, message", [
    ("", "{f}: no episodes"),
    ("\n\n", "{f}: no episodes"),
    ('{"format":1,"lost":true}\n', "{f}: no episodes"),
    ('{"format":1,"kind":"multi","tasks":["push_red"],"success":[true]}\n{not json\n', "{f}:2: not JSON"),
    ('{"kind":"multi","tasks":["push_red"],"success":[true]}\n', "{f}:1: not a results line of mcil eval"),
    ('{"format":1,"kind":"multi","tasks":["push_red"],"success":[true, false]}\n', "{f}:1: \"success\" must be"),
    ('{"format":1,"kind":"multi","tasks":[],"success":[]}\n', "{f}:1: \"tasks\" must be a non-empty list"),
    ('{"format":1,"kind":"dance","tasks":["push_red"],"success":[true]}\n', "{f}:1: \"kind\" must be"),
    ('[1, 2]\n', "{f}:1: not a results line"),
])
def test_malformed_results_are_refused(tmp_path, content, message):
    f = tmp_path / "bad.jsonl"
    f.write_text(content)
    out = tmp_path / "x.png"
    r = run_script("tasks", "--out", out, f)
    assert r.returncode == 1
    assert message.format(f=f) in r.stderr, r.stderr
    assert r.stderr.startswith("plots.py tasks: error: ")
    assert not out.exists()


def test_a_torn_last_line_is_skipped_with_a_warning(tmp_path):
    f = write_jsonl(tmp_path / "torn.jsonl", [episode("push_red", True)], tail='{"format":1,"kind":"mu')
    assert len(plots.read_results(str(f))) == 1
    r = run_script("tasks", "--out", tmp_path / "x.png", f)
    assert r.returncode == 0 and f"{f}:2: torn last line skipped" in r.stderr, r.stderr


def test_other_bad_inputs_are_refused(tmp_path):
    missing = tmp_path / "missing.jsonl"
    r = run_script("tasks", "--out", tmp_path / "x.png", missing)
    assert r.returncode == 1 and f"{missing}: no such file or directory" in r.stderr, r.stderr
    # a live results file holds a parameter version per step: one must be picked
    live = write_jsonl(tmp_path / "live.jsonl", [episode("push_red", True, step=s) for s in (100, 2100)])
    r = run_script("tasks", "--out", tmp_path / "x.png", live)
    assert r.returncode == 1 and "2 parameter versions (param_step 100, 2100); pick one with --step" in r.stderr
    assert run_script("tasks", "--out", tmp_path / "x.png", "--step", "2100", live).returncode == 0
    r = run_script("tasks", "--out", tmp_path / "x.png", "--step", "7", live)
    assert r.returncode == 1 and "no episodes of param_step 7" in r.stderr
    # a summary has no per-task counts; a damaged summary; a results file without chains
    summary_only = tmp_path / "summary_only"
    summary_only.mkdir()
    (summary_only / "results.summary.json").write_text('{"rows": [')
    r = run_script("tasks", "--out", tmp_path / "x.png", summary_only)
    assert r.returncode == 1 and "no results.jsonl or results.jsonl.gz" in r.stderr, r.stderr
    r = run_script("chains", "--out", tmp_path / "x.png", summary_only)
    assert r.returncode == 1 and "results.summary.json: not JSON" in r.stderr, r.stderr
    r = run_script("chains", "--out", tmp_path / "x.png", live)
    assert r.returncode == 1 and "give one checkpoint's results" in r.stderr, r.stderr
    # a run directory with nothing to draw; a damaged live results file; a bad metrics row
    empty = tmp_path / "empty"
    empty.mkdir()
    r = run_script("curve", "--out", tmp_path / "x.png", empty)
    assert r.returncode == 1 and "neither live-results.jsonl[.gz] nor metrics.tsv" in r.stderr, r.stderr
    bad = make_run(tmp_path / "bad", bad_line=True)
    r = run_script("curve", "--out", tmp_path / "x.png", bad)
    assert r.returncode == 1 and "live-results.jsonl:110: not JSON" in r.stderr, r.stderr
    (bad / "live-results.jsonl").unlink()
    with open(bad / "ckpt" / "metrics.tsv", "a") as f:
        f.write("4050\tnan?\t486.0\n")
    r = run_script("curve", "--out", tmp_path / "x.png", bad)
    assert r.returncode == 1 and "metrics.tsv:82: step or loss is not a number" in r.stderr, r.stderr
    # an unwritable output; a bad --size
    ok = write_jsonl(tmp_path / "ok.jsonl", small_results())
    r = run_script("tasks", "--out", tmp_path / "no" / "dir" / "x.png", ok)
    assert r.returncode == 1 and "cannot write" in r.stderr, r.stderr
    r = run_script("tasks", "--out", tmp_path / "x.png", "--size", "big", ok)
    assert r.returncode == 2 and "WIDTHxHEIGHT" in r.stderr
