#!/usr/bin/python3
"""Charts of mcil's results, drawn with matplotlib (evaluator/README.md "Charts").

    plots.py tasks  --out F.png RESULTS[:LABEL] ...   per-task Multi-18 success, one panel per run
    plots.py chains --out F.png RUN[:LABEL] ...       Chain-N success against N, one line per run
    plots.py curve  --out F.png RUN[:LABEL] ...       live Multi-18 success and loss during training

RESULTS is a results file of `mcil eval` (JSON lines, may be gzipped) or a run directory holding
results.jsonl[.gz]. For chains, RUN is a run directory (its results.summary.json, else its results
file), a summary JSON or a results file. For curve, RUN is a run directory with live-results.jsonl
[.gz] and/or metrics.tsv (in the directory or in its ckpt/). Intervals are 95%: Wilson over
episodes for Multi-18, a bootstrap over sequences for Chain-N (the summary's own when read from one).
A results file of several checkpoints (method, param_step, param_version, start scheme): tasks
picks one with --step, --method and/or --version I (its index in the file, from 0, as `mcil
results --png` passes it). Run with Debian's /usr/bin/python3 and python3-matplotlib (deploy/install-deps.sh).
"""
import argparse
import bisect
import csv
import gzip
import json
import math
import os
import sys
from collections import namedtuple

try:
    import numpy as np
except ImportError as e:  # numpy comes with python3-matplotlib
    sys.exit(f"plots.py: needs numpy for {sys.executable} ({e}); on Debian: apt-get install python3-matplotlib")

# the 18 tasks in the paper's (sim::Task) order: the rows of the per-task chart, top to bottom.
TASKS = ["open_sliding", "close_sliding", "open_drawer", "close_drawer", "grasp_flat", "grasp_lift",
         "grasp_upright", "knock", "pull_out_shelf", "put_in_shelf", "push_red", "push_green", "push_blue",
         "rotate_left", "rotate_right", "sweep", "sweep_left", "sweep_right"]
# instruction sets in the order their bars are drawn; any other set (a file) comes after them.
SET_ORDER = ["test", "people", "train", "ood_syn"]
SET_LABELS = {"test": "test instructions", "people": "people's instructions", "train": "train instructions",
              "ood_syn": "OOD-syn instructions", "": "instructions (set not recorded)"}

# one plotted value: `ok` of `n`, the plotted rate and its 95% interval, as fractions.
Rate = namedtuple("Rate", "name ok n rate lo hi")
# one point of the learning curve: the live Multi-18 episodes of one published parameter step.
CurvePoint = namedtuple("CurvePoint", "step ok n rate lo hi")


class InputError(Exception):
    """a file that cannot be plotted; the message names the file (and line)."""


# ---- statistics (the same formulas as evaluator/results.cc) ----

def wilson95(k, n):
    """95% Wilson score interval of k successes in n trials, as fractions (n = 0: [0, 1])."""
    if n <= 0:
        return 0.0, 1.0
    z = 1.959963984540054
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, mid - half), min(1.0, mid + half)


def bootstrap95(scores, resamples=2000, seed=1):
    """95% percentile bootstrap interval of the mean of `scores` (fixed seed, so repeatable; its
    random draws are not those of mcil's bootstrap95, so the bounds may differ by a few tenths)."""
    x = np.asarray(scores, dtype=float)
    if x.size == 0:
        return 0.0, 1.0
    rng = np.random.default_rng(seed)
    means = np.sort(x[rng.integers(0, x.size, size=(resamples, x.size))].mean(axis=1))
    at = lambda q: float(means[min(resamples - 1, int(q * (resamples - 1) + 0.5))])  # noqa: E731
    return at(0.025), at(0.975)


# ---- reading what mcil writes ----

def open_text(path):
    """a text file, gunzipped when its name ends in .gz."""
    try:
        return gzip.open(path, "rt") if path.endswith(".gz") else open(path)
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror or e})")


def read_lines(path):
    """[(line number, text)] of the non-blank lines; a last line without its newline that is not
    whole JSON (a write cut short) is dropped with a warning, as `mcil results` does."""
    try:
        with open_text(path) as f:
            text = f.read()
    except (OSError, EOFError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: cannot read ({e})")
    lines = text.split("\n")
    out = [(no, line) for no, line in enumerate(lines, 1) if line.strip()]
    if out and out[-1][0] == len(lines) and not text.endswith("\n"):
        try:
            json.loads(out[-1][1])
        except json.JSONDecodeError:
            print(f"plots.py: warning: {path}:{out[-1][0]}: torn last line skipped", file=sys.stderr)
            out.pop()
    return out


START_SCHEMES = ("neutral", "after_task")  # evaluator/episode.h start_scheme_name


def checkpoint_key(r):
    """what tells one checkpoint's episodes from another's, as `mcil results` tables them
    (evaluator/results.cc summarize): method, param_step, param_version, start scheme."""
    return (r.get("method", ""), r.get("param_step", 0), r.get("param_version", ""), r.get("starts", "neutral"))


def read_results(path):
    """the episodes of a results file: dicts with kind, tasks, success (checked), "starts"
    (neutral when absent) and "_version", the index of the episode's checkpoint (checkpoint_key)
    in the order the file first names it, lost lines included, as `mcil results` numbers its
    tables; lost episodes are left out. Every malformed line is an error naming the file and line."""
    episodes, versions = [], {}
    for no, line in read_lines(path):
        where = f"{path}:{no}"
        try:
            r = json.loads(line)
        except json.JSONDecodeError as e:
            raise InputError(f"{where}: not JSON ({e.msg})")
        if not isinstance(r, dict) or r.get("format") != 1:
            raise InputError(f"{where}: not a results line of mcil eval (no \"format\": 1)")
        r.setdefault("starts", "neutral")
        if r["starts"] not in START_SCHEMES:
            raise InputError(f"{where}: \"starts\" must be one of {', '.join(START_SCHEMES)}, not {r['starts']!r}")
        try:
            r["_version"] = versions.setdefault(checkpoint_key(r), len(versions))
        except TypeError:  # a list or object where a name or step belongs: not hashable
            raise InputError(f"{where}: \"method\", \"param_step\" and \"param_version\" must be a name, a whole "
                             "number and a name")
        if r.get("lost"):
            continue
        if r.get("kind") not in ("multi", "chain"):
            raise InputError(f"{where}: \"kind\" must be \"multi\" or \"chain\", not {r.get('kind')!r}")
        tasks, success = r.get("tasks"), r.get("success")
        if not isinstance(tasks, list) or not tasks or not all(isinstance(t, str) for t in tasks):
            raise InputError(f"{where}: \"tasks\" must be a non-empty list of task names")
        if not isinstance(success, list) or len(success) != len(tasks) or \
                not all(isinstance(s, bool) for s in success):
            raise InputError(f"{where}: \"success\" must be one true/false per task")
        if r["kind"] == "multi" and len(tasks) != 1:
            raise InputError(f"{where}: a Multi-18 episode has one task, not {len(tasks)}")
        r.setdefault("param_step", 0)
        if not isinstance(r["param_step"], int):
            raise InputError(f"{where}: \"param_step\" must be a whole number")
        episodes.append(r)
    if not episodes:
        raise InputError(f"{path}: no episodes")
    return episodes


def read_summary(path):
    """the rows of a benchmark summary (<results>.summary.json of `mcil eval --benchmark standard`)."""
    try:
        with open_text(path) as f:
            j = json.load(f)
    except json.JSONDecodeError as e:
        raise InputError(f"{path}: not JSON ({e.msg}, line {e.lineno})")
    except (OSError, EOFError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: cannot read ({e})")
    if not isinstance(j, dict) or not isinstance(j.get("rows"), list):
        raise InputError(f"{path}: not a benchmark summary (no \"rows\" list)")
    for i, row in enumerate(j["rows"]):
        if not isinstance(row, dict) or not all(k in row for k in ("name", "ok", "n", "rate", "interval95")):
            raise InputError(f"{path}: row {i} lacks name, ok, n, rate or interval95")
    return j


def read_metrics(path):
    """the learner's metrics.tsv as [{"step", "loss", "seconds"}] (seconds None when absent)."""
    rows = []
    try:
        with open_text(path) as f:
            reader = csv.DictReader(f, delimiter="\t")
            if not reader.fieldnames or "step" not in reader.fieldnames or "loss" not in reader.fieldnames:
                raise InputError(f"{path}: no header with step and loss columns")
            for row in reader:
                try:
                    seconds = row.get("seconds")
                    rows.append({"step": int(row["step"]), "loss": float(row["loss"]),
                                 "seconds": float(seconds) if seconds not in (None, "") else None})
                except (TypeError, ValueError):
                    raise InputError(f"{path}:{reader.line_num}: step or loss is not a number")
    except (OSError, EOFError, UnicodeDecodeError, csv.Error) as e:
        raise InputError(f"{path}: cannot read ({e})")
    if not rows:
        raise InputError(f"{path}: no rows")
    return rows


def split_label(spec):
    """"PATH:LABEL" -> (PATH, LABEL) (a spec that is itself an existing path has no label); without a
    label, the run's name: the directory's, or the file's (its directory's when the file has one of
    mcil's own names)."""
    path, label = spec, ""
    if not os.path.exists(spec) and ":" in spec:
        path, _, label = spec.rpartition(":")
    if label:
        return path, label
    path = path.rstrip("/")
    name = os.path.basename(path)
    if os.path.isfile(path) and name.split(".")[0] in ("results", "live-results"):
        name = os.path.basename(os.path.dirname(os.path.abspath(path)))
    return path, name


def find_in_run(run_dir, names):
    """the first of `names` present in run_dir, or None."""
    for name in names:
        p = os.path.join(run_dir, name)
        if os.path.isfile(p):
            return p
    return None


def results_path(path):
    """a results file, or the results.jsonl[.gz] of a run directory."""
    if not os.path.isdir(path):
        if not os.path.exists(path):
            raise InputError(f"{path}: no such file or directory")
        return path
    found = find_in_run(path, ["results.jsonl", "results.jsonl.gz"])
    if not found:
        raise InputError(f"{path}: no results.jsonl or results.jsonl.gz (a summary JSON has no per-task counts)")
    return found


# ---- data preparation: what each chart plots ----

def one_checkpoint(episodes, path, step=None, how=None, version=None, method=None):
    """the episodes of one checkpoint (checkpoint_key); with several in the file, `step`,
    `method` and `version` (the checkpoint's index in the file, from 0, as `mcil results` numbers
    them) pick one: a live results file holds a version per published step, an --append of two
    checkpoints at the same step (--method scripted and an untrained model) needs --version or
    --method."""
    if version is not None:
        episodes = [r for r in episodes if r["_version"] == version]
        if not episodes:
            raise InputError(f"{path}: no episodes of checkpoint {version} (counted from 0 in file order)")
    if method is not None:
        episodes = [r for r in episodes if r.get("method", "") == method]
        if not episodes:
            raise InputError(f"{path}: no episodes of method {method}" +
                             (f" in checkpoint {version}" if version is not None else ""))
    if step is not None:
        episodes = [r for r in episodes if r["param_step"] == step]
        if not episodes:
            raise InputError(f"{path}: no episodes of param_step {step}" +
                             (f" in checkpoint {version}" if version is not None else "") +
                             (f" of method {method}" if method is not None else ""))
    keys = sorted({(r["_version"],) + checkpoint_key(r) for r in episodes})
    if len(keys) > 1:
        if len({k[2] for k in keys}) > 1:
            steps = ", ".join(str(s) for s in sorted({k[2] for k in keys}))
            raise InputError(f"{path}: holds {len(keys)} parameter versions (param_step {steps}); "
                             f"{how or 'pick one with --step'}")
        listed = "; ".join(f"{i}: {m} {v}" + (f", starts {st}" if st != "neutral" else "") for i, m, _, v, st in keys)
        raise InputError(f"{path}: holds {len(keys)} checkpoints at param_step {keys[0][2]} ({listed}); "
                         f"{how or 'pick one with --version I (the number before its name) or --method M'}")
    return episodes


def ordered(names, order):
    """names in `order` first, then the others sorted."""
    return [n for n in order if n in names] + sorted(n for n in names if n not in order)


def task_rates(episodes):
    """{instruction set: [Rate per task, in TASKS order]} of the Multi-18 episodes, sets in
    SET_ORDER; each rate is ok / n with its Wilson interval."""
    counts = {}  # set -> task -> [ok, n]
    for r in episodes:
        if r["kind"] != "multi":
            continue
        c = counts.setdefault(r.get("instruction_set", ""), {}).setdefault(r["tasks"][0], [0, 0])
        c[0] += r["success"][0]
        c[1] += 1
    out = {}
    for s in ordered(counts, SET_ORDER):
        out[s] = [Rate(t, ok, n, ok / n, *wilson95(ok, n))
                  for t in ordered(counts[s], TASKS) for ok, n in [counts[s][t]]]
    return out


def multi18_mean(rates):
    """the Multi-18 figure of one set's per-task rates: the mean over tasks, with the Wilson
    interval of the pooled episodes (as `mcil results` prints it; the same with equal counts)."""
    ok, n = sum(r.ok for r in rates), sum(r.n for r in rates)
    return Rate("Multi-18", ok, n, sum(r.rate for r in rates) / len(rates), *wilson95(ok, n))


def chain_rates_from_episodes(episodes):
    """[Rate per chain length] of the paper's-protocol chain episodes: the mean over sequences of
    stages done / N, with a bootstrap interval over sequences. Chains of the continue protocol
    (or with no chain_protocol: older files) are not the paper's Chain-N and are left out."""
    scores, stages, skipped = {}, {}, 0
    for r in episodes:
        if r["kind"] != "chain":
            continue
        if r.get("chain_protocol") != "paper":
            skipped += 1
            continue
        done, total = sum(r["success"]), len(r["success"])
        scores.setdefault(total, []).append(done / total)
        stages[total] = [a + b for a, b in zip(stages.get(total, [0, 0]), (done, total))]
    if skipped:
        print(f"plots.py: warning: {skipped} chain episodes not by the paper's protocol left out", file=sys.stderr)
    return [Rate(f"Chain-{k}", stages[k][0], stages[k][1], float(np.mean(scores[k])), *bootstrap95(scores[k]))
            for k in sorted(scores)]


def chain_rates_from_summary(summary, path):
    """[Rate per chain length] of a benchmark summary's Chain-N rows (rate and interval as mcil wrote them)."""
    rates = [Rate(row["name"], row["ok"], row["n"], row["rate"], *row["interval95"])
             for row in summary["rows"] if str(row["name"]).startswith("Chain-")]
    if not rates:
        raise InputError(f"{path}: no Chain-N rows")
    return sorted(rates, key=chain_length)


def chain_length(rate):
    return int(rate.name.split("-")[1])


def chain_rates(path):
    """Chain-N of a run directory (its summary, else its results file), a summary or a results file."""
    if os.path.isdir(path):
        summary = find_in_run(path, ["results.summary.json"])
        path = summary or results_path(path)
    elif not os.path.exists(path):
        raise InputError(f"{path}: no such file or directory")
    if path.endswith(".json"):
        return chain_rates_from_summary(read_summary(path), path)
    rates = chain_rates_from_episodes(one_checkpoint(read_results(path), path, how="give one checkpoint's results"))
    if not rates:
        raise InputError(f"{path}: no Chain-N episodes by the paper's protocol")
    return rates


def live_curve(episodes):
    """[CurvePoint per param_step] of the live evaluator's Multi-18 episodes, pooled over tasks."""
    counts = {}
    for r in episodes:
        if r["kind"] == "multi":
            c = counts.setdefault(r["param_step"], [0, 0])
            c[0] += r["success"][0]
            c[1] += 1
    return [CurvePoint(s, ok, n, ok / n, *wilson95(ok, n)) for s in sorted(counts) for ok, n in [counts[s]]]


def minutes_at(metrics, step):
    """the learner's wall minutes at `step`: its metrics row at or just after it (rows every 50
    steps); rows without seconds are passed over."""
    timed = [m for m in metrics if m["seconds"] is not None]
    if not timed:
        raise InputError("metrics.tsv has no seconds column: plot against steps")
    steps = [m["step"] for m in timed]
    return timed[min(bisect.bisect_left(steps, step), len(timed) - 1)]["seconds"] / 60.0


def run_curves(run_dir):
    """(live CurvePoints or None, metrics rows or None) of a run directory; at least one is there."""
    if not os.path.isdir(run_dir):
        raise InputError(f"{run_dir}: not a run directory")
    live = find_in_run(run_dir, ["live-results.jsonl", "live-results.jsonl.gz"])
    metrics = find_in_run(run_dir, ["metrics.tsv", "ckpt/metrics.tsv"])
    if not live and not metrics:
        raise InputError(f"{run_dir}: neither live-results.jsonl[.gz] nor metrics.tsv (or ckpt/metrics.tsv)")
    points = live_curve(read_results(live)) if live else None
    return points, read_metrics(metrics) if metrics else None


# ---- drawing ----

def pyplot():
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as e:
        raise InputError(f"needs matplotlib for {sys.executable} ({e}); on Debian: apt-get install python3-matplotlib "
                         "(deploy/install-deps.sh)")
    return plt


def new_figure(size_px, default_px):
    """a figure of exactly size_px (or default_px) pixels at 100 dpi (+0.1: matplotlib truncates
    inches x dpi to whole pixels, and 10.2 x 100 is 1019.99...)."""
    w, h = size_px or default_px
    return pyplot().figure(figsize=((w + 0.1) / 100, (h + 0.1) / 100), dpi=100)


def save(fig, out):
    try:
        fig.savefig(out, dpi=100)
    except OSError as e:
        raise InputError(f"{out}: cannot write ({e.strerror or e})")
    pyplot().close(fig)
    print(f"wrote {out}")


def percent_axis(ax, axis):
    ticks = [0, 25, 50, 75, 100]
    (ax.set_xticks if axis == "x" else ax.set_yticks)(ticks)
    (ax.set_xlim if axis == "x" else ax.set_ylim)(0, 100)
    ax.grid(True, axis=axis, alpha=0.35)


def draw_tasks(runs, out, size_px=None):
    """runs: [(label, subtitle, {set: [task Rates]}, [chain Rates])]. One panel per run: a row per
    task (horizontal bars, one per instruction set, with Wilson whiskers), then Multi-18 and Chain-N."""
    sets = ordered({s for _, _, by_set, _ in runs for s in by_set}, SET_ORDER)
    colors = dict(zip(sets, ["tab:blue", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:olive"]))
    # the rows, the same in every panel: the tasks of any run, a gap, Multi-18, the chain lengths
    names = ordered({r.name for _, _, by_set, _ in runs for rates in by_set.values() for r in rates}, TASKS)
    chain_names = [f"Chain-{k}" for k in sorted({chain_length(c) for _, _, _, chains in runs for c in chains})]
    summary = (["Multi-18 (mean)"] if names else []) + chain_names
    rows = names + ([""] if names and summary else []) + summary  # "" is the gap
    fig = new_figure(size_px, (180 + 420 * len(runs), 820))
    axes = fig.subplots(1, len(runs), sharey=True, squeeze=False)[0]
    for ax, (label, subtitle, by_set, chains) in zip(axes, runs):
        height = 0.8 / max(1, len(by_set))
        for i, s in enumerate(ordered(by_set, SET_ORDER)):
            rates = {r.name: r for r in by_set[s]}
            rates["Multi-18 (mean)"] = multi18_mean(by_set[s])
            ys = [rows.index(n) - 0.4 + height * (i + 0.5) for n in rows if n in rates]
            bars = [rates[n] for n in rows if n in rates]
            draw_bars(ax, ys, bars, height, colors[s], SET_LABELS.get(s, s))
        ys = [rows.index(c.name) for c in chains]
        draw_bars(ax, ys, chains, 0.8, "tab:green", "Chain-N, the paper's protocol (bootstrap interval over sequences)")
        ax.set_yticks([i for i, n in enumerate(rows) if n])
        ax.set_yticklabels([n for n in rows if n])
        ax.set_ylim(len(rows) - 0.4, -0.6)  # first task at the top
        percent_axis(ax, "x")
        ax.set_xlim(0, 103)  # room for the whiskers of 100%
        ax.set_xlabel("success (%)")
        ax.set_title(f"{label}\n{subtitle}", fontsize=10)
    legend = {}  # label -> handle, over every panel
    for ax in axes:
        legend.update(zip(*reversed(ax.get_legend_handles_labels())))
    fig.legend(legend.values(), legend.keys(), loc="lower center", ncol=min(3, len(legend)), fontsize=8, frameon=False)
    fig.suptitle("Multi-18 success per task and Chain-N; whiskers: 95% intervals (Wilson over episodes)", fontsize=11)
    fig.tight_layout(rect=(0, 0.045, 1, 1))
    save(fig, out)


def draw_bars(ax, ys, rates, height, color, label):
    if not rates:
        return
    x = [100 * r.rate for r in rates]
    ax.barh(ys, x, height=height, color=color, label=label, xerr=whiskers(rates),
            error_kw={"ecolor": "black", "elinewidth": 0.8, "capsize": 2})
    for y, v in zip(ys, x):  # the value, inside the bar near its base (outside when the bar is short)
        inside = v >= 12
        ax.text(1 if inside else v + 1, y, f"{v:.0f}" if v >= 99.5 or v < 0.5 else f"{v:.1f}", va="center",
                fontsize=6.5, color="white" if inside else "black")


def whiskers(rates):
    """matplotlib's [below, above] error lengths in % (never negative: a Multi-18 mean over tasks
    of unequal counts can lie outside the pooled interval)."""
    return [[max(0.0, 100 * (r.rate - r.lo)) for r in rates], [max(0.0, 100 * (r.hi - r.rate)) for r in rates]]


def draw_chains(runs, out, size_px=None):
    """runs: [(label, [chain Rates])]: success against N, a line per run, whiskers at 95%."""
    fig = new_figure(size_px, (720, 460))
    ax = fig.subplots()
    spread = min(0.25, 0.06 * (len(runs) - 1))  # runs side by side at each N
    offsets = np.linspace(-spread, spread, len(runs))
    for (label, rates), dx in zip(runs, offsets):
        ns = [chain_length(r) for r in rates]
        y = [100 * r.rate for r in rates]
        ax.errorbar([n + dx for n in ns], y, yerr=whiskers(rates), marker="o", ms=4, capsize=3, label=label)
        if len(runs) <= 2:  # the values: the first run's above its whiskers, the second's below
            for n, r in zip(ns, rates):
                above = dx <= 0
                ax.annotate(f"{100 * r.rate:.1f}%", (n + dx, 100 * (r.hi if above else r.lo)),
                            xytext=(0, 4 if above else -4), textcoords="offset points", ha="center",
                            va="bottom" if above else "top", fontsize=8)
    ns = sorted({chain_length(r) for _, rates in runs for r in rates})
    ax.set_xticks(ns)
    ax.set_xticklabels([f"Chain-{n}" for n in ns])
    ax.set_xlim(ns[0] - 0.4, ns[-1] + 0.4)
    ax.set_xlabel("tasks in the sequence (N)")
    ax.set_ylabel("success (%): stages done / N")
    percent_axis(ax, "y")
    ax.set_title("Chain-N success (the paper's protocol), with 95% intervals (bootstrap over sequences)", fontsize=10)
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    save(fig, out)


def draw_curve(runs, out, x_axis="steps", size_px=None):
    """runs: [(label, live CurvePoints or None, metrics rows or None)]: the live Multi-18 success
    (Wilson band) above, the training loss below, against steps or the learner's wall minutes."""
    with_live = any(points for _, points, _ in runs)
    with_loss = any(metrics for _, _, metrics in runs)
    fig = new_figure(size_px, (820, 620 if with_live and with_loss else 420))
    axes = list(fig.subplots(int(with_live) + int(with_loss), 1, sharex=True, squeeze=False)[:, 0])
    ax_live = axes.pop(0) if with_live else None
    ax_loss = axes.pop(0) if with_loss else None
    for i, (label, points, metrics) in enumerate(runs):
        color = f"C{i}"
        if points:
            x = [p.step if x_axis == "steps" else minutes_at(metrics, p.step) for p in points]
            ax_live.plot(x, [100 * p.rate for p in points], marker="o", ms=3, color=color,
                         label=f"{label} ({points[-1].n} episodes a point)")
            ax_live.fill_between(x, [100 * p.lo for p in points], [100 * p.hi for p in points], color=color, alpha=0.15)
        if metrics:
            rows = [m for m in metrics if x_axis == "steps" or m["seconds"] is not None]
            x = [m["step"] if x_axis == "steps" else m["seconds"] / 60.0 for m in rows]
            ax_loss.plot(x, [m["loss"] for m in rows], lw=1, color=color, label=label)
    if ax_live:
        ax_live.set_ylabel("Multi-18 success (%)")
        percent_axis(ax_live, "y")
        ax_live.grid(True, axis="x", alpha=0.35)
        ax_live.set_title("Multi-18 success of the live evaluator (shaded: 95% Wilson interval)", fontsize=10)
        ax_live.legend(loc="upper left", fontsize=8)
    if ax_loss:
        ax_loss.set_ylabel("training loss (total)")
        ax_loss.grid(True, alpha=0.35)
        ax_loss.set_title("training loss (metrics.tsv)", fontsize=10)
        ax_loss.legend(loc="upper right", fontsize=8)
    bottom = ax_loss or ax_live
    bottom.set_xlabel("training step" if x_axis == "steps" else "training wall time (minutes)")
    bottom.set_xlim(left=0)
    fig.suptitle("Learning curve", fontsize=11)
    fig.tight_layout()
    save(fig, out)


# ---- command line ----

def cmd_tasks(a):
    runs = []
    for spec in a.inputs:
        path, label = split_label(spec)
        path = results_path(path)
        episodes = one_checkpoint(read_results(path), path, a.step, version=a.version, method=a.method)
        by_set, chains = task_rates(episodes), chain_rates_from_episodes(episodes)
        if not by_set and not chains:
            raise InputError(f"{path}: no Multi-18 episodes and no Chain-N episodes by the paper's protocol")
        r = episodes[0]
        subtitle = f"step {r['param_step']}, method {r.get('method', '?')}"
        if r["starts"] != "neutral":
            subtitle += f", starts {r['starts']}"
        runs.append((label, subtitle, by_set, chains))
    draw_tasks(runs, a.out, a.size)


def cmd_chains(a):
    draw_chains([(label, chain_rates(path)) for path, label in map(split_label, a.inputs)], a.out, a.size)


def cmd_curve(a):
    runs = []
    for path, label in map(split_label, a.inputs):
        points, metrics = run_curves(path)
        if a.x == "minutes":
            timed = [m for m in metrics or [] if m["seconds"] is not None]
            if not timed:
                raise InputError(f"{path}: --x minutes needs a metrics.tsv with a seconds column")
            if len(timed) < len(metrics):
                print(f"plots.py: warning: {path}: {len(metrics) - len(timed)} metrics.tsv rows without seconds "
                      "left out of the minutes axis", file=sys.stderr)
            metrics = timed
        runs.append((label, points, metrics))
    draw_curve(runs, a.out, a.x, a.size)


def pixels(text):
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give WIDTHxHEIGHT in pixels, e.g. 800x600")
    if not (100 <= w <= 8000 and 100 <= h <= 8000):
        raise argparse.ArgumentTypeError(f"{text!r}: width and height must be 100-8000 pixels")
    return w, h


def parser():
    ap = argparse.ArgumentParser(prog="plots.py", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="chart", required=True)
    for name, fn, what, inputs in (
            ("tasks", cmd_tasks, "per-task Multi-18 success (and Chain-N) of one checkpoint per panel",
             "results file (JSON lines, .gz allowed) or run directory, optionally :LABEL"),
            ("chains", cmd_chains, "Chain-N success against N, a line per run",
             "run directory, summary JSON or results file, optionally :LABEL"),
            ("curve", cmd_curve, "live Multi-18 success and training loss against steps or minutes",
             "run directory (live-results.jsonl[.gz], metrics.tsv), optionally :LABEL")):
        p = sub.add_parser(name, help=what, description=what)
        p.add_argument("inputs", nargs="+", metavar="INPUT", help=inputs)
        p.add_argument("--out", required=True, help="the PNG to write")
        p.add_argument("--size", type=pixels, help="WIDTHxHEIGHT in pixels (default: each chart's own)")
        if name == "tasks":
            p.add_argument("--step", type=int, help="the param_step to plot, when a file holds several")
            p.add_argument("--version", type=int, metavar="I",
                           help="the checkpoint to plot by its index in the file (from 0, in the order the file "
                                "first names each method, param_step, param_version and start scheme), as "
                                "`mcil results` numbers its tables")
            p.add_argument("--method", metavar="M", help="only the episodes of this method (lang, scripted, ...)")
        if name == "curve":
            p.add_argument("--x", choices=["steps", "minutes"], default="steps",
                           help="x axis: training steps (default) or the learner's wall minutes")
        p.set_defaults(run=fn)
    return ap


def main(argv=None):
    a = parser().parse_args(argv)
    try:
        a.run(a)
    except InputError as e:
        print(f"plots.py {a.chart}: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
