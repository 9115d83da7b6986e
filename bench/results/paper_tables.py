#!/usr/bin/python3
"""The tables of bench/results/paper_tables.sh: our cells beside the paper's numbers.

    paper_tables.py checkpoint SUMMARY          the checkpoint a run's results.summary.json names
    paper_tables.py finished SUMMARY STEPS      exit 0 when SUMMARY exists and is of step >= STEPS
    paper_tables.py write CELLS.tsv OUT.md INVOCATION [CHART.png ...]   the markdown page

CELLS.tsv (written by paper_tables.sh) has one cell a line: name, group (table1, ood, lang,
starts), label, training seed, variant, results file, base summary, command, minutes, log.
Standard library only (json, no numpy), for Debian's /usr/bin/python3.
"""
import datetime
import json
import os
import re
import subprocess
import sys
from collections import namedtuple

# the interval formulas live in one place, evaluator/plots.py (the same as evaluator/results.cc)
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "evaluator"))
from plots import wilson95  # noqa: E402

# the paper (Lynch & Sermanet, "Language Conditioned Imitation Learning over Unstructured Data",
# RSS 2021): Table 1 (tab:main_results), success
# "± confidence intervals over 3 seeded training runs" (its appendix), state-input rows:
# (Multi-18, Chain-4). LfP has a pixel row only; MCIL (every context at once) is not in it.
PAPER_STATES = {
    "LangBC": ((38.5, 6.3), (13.9, 1.4)),
    "Restricted LangLfP": ((88.0, 1.4), (64.2, 1.5)),
    "LangLfP": ((88.5, 2.9), (63.2, 0.9)),
    "TransferLangLfP": ((90.5, 0.8), (71.8, 1.6)),
}
PAPER_PIXELS = {
    "LangBC": ((20.0, 3.0), (7.1, 1.5)),
    "Restricted LangLfP": ((47.1, 2.0), (25.0, 2.0)),
    "LfP": ((66.4, 2.2), (53.0, 5.0)),
    "LangLfP": ((68.6, 1.7), (52.1, 2.0)),
    "TransferLangLfP": ((74.1, 1.5), (61.8, 1.1)),
}
# Table 2 (tab:ood), OOD-syn (~15k synonym instructions).
PAPER_OOD = {"LangLfP": (37.6, 2.3), "TransferLangLfP": (60.2, 3.2)}
CONFIGS = {"LangBC": "langbc", "Restricted LangLfP": "restricted", "LfP": "lfp", "LangLfP": "cpu",
           "TransferLangLfP": "transfer", "MCIL": "mcil"}
ROWS = ["Multi-18 (test)", "Multi-18 (people)", "Chain-2", "Chain-3", "Chain-4"]

Cell = namedtuple("Cell", "name group label seed variant results base command minutes log")
# a success rate with its 95% interval, as fractions; ok of n trials.
Rate = namedtuple("Rate", "rate lo hi ok n")


def fail(msg):
    sys.exit(f"paper_tables.py: {msg}")


# ---- reading what mcil writes

def load_json(path):
    try:
        with open(path) as f:
            return json.load(f)
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as e:
        fail(f"{path}: {e}")


def summary_rows(path):
    """{row name: Rate} of a results.summary.json (mcil eval --benchmark standard); None if absent.
    A summary that is not of that shape is an error naming the file and row."""
    j = load_json(path)
    if j is None:
        return None
    if not isinstance(j, dict) or not isinstance(j.get("rows", []), list):
        fail(f"{path}: not a benchmark summary (no \"rows\" list)")
    rows = {}
    for i, r in enumerate(j.get("rows", [])):
        try:
            lo, hi = r["interval95"]
            rows[str(r["name"])] = Rate(float(r["rate"]), float(lo), float(hi), int(r["ok"]), int(r["n"]))
        except (KeyError, TypeError, ValueError) as e:
            fail(f"{path}: row {i}: not a summary row (name, rate, interval95 [lo, hi], ok, n): {e!r}")
    return rows




START_SCHEMES = ("neutral", "after_task")  # evaluator/episode.h start_scheme_name; no field: neutral


def multi18_rate(path, starts="neutral"):
    """the Multi-18 success of a results file (JSON lines of mcil eval), with a Wilson interval;
    None if absent. Lost episodes and chains are left out. Every episode must have started as
    `starts` says (its "starts" field, neutral when absent): a file of the other scheme is not
    this cell's. A torn last line (no newline at the end, not JSON: a write cut short) is skipped
    with a warning, as `mcil results` does; any other bad line is an error naming the file and line."""
    if not os.path.exists(path):
        return None
    try:
        with open(path) as f:
            text = f.read()
    except (OSError, UnicodeDecodeError) as e:
        fail(f"{path}: cannot read ({e})")
    lines = text.split("\n")
    ok = n = 0
    for no, line in enumerate(lines, 1):
        if not line.strip():
            continue
        where = f"{path}:{no}"
        try:
            r = json.loads(line)
        except ValueError as e:
            if no == len(lines) and not text.endswith("\n"):
                print(f"paper_tables.py: warning: {where}: torn last line skipped", file=sys.stderr)
                continue
            fail(f"{where}: not JSON ({e})")
        if not isinstance(r, dict) or r.get("format") != 1:
            fail(f"{where}: not a results line of mcil eval (no \"format\": 1)")
        got = r.get("starts", "neutral")
        if got not in START_SCHEMES:
            fail(f"{where}: \"starts\" must be one of {', '.join(START_SCHEMES)}, not {got!r}")
        if got != starts:
            fail(f"{where}: an episode with starts {got}, in a cell of {starts} starts (mcil eval --starts {starts})")
        if r.get("lost") or r.get("kind") != "multi":
            continue
        success = r.get("success")
        if not isinstance(success, list) or not success or not all(isinstance(x, bool) for x in success):
            fail(f"{where}: \"success\" must be a list of true/false")
        ok += sum(1 for x in success if x)
        n += len(success)
    lo, hi = wilson95(ok, n)
    return Rate(ok / n if n else 0.0, lo, hi, ok, n)


def cell_starts(c):
    """the start scheme of an evaluation cell's episodes: after_task for the Fig. 12 cells."""
    return "after_task" if c.group == "starts" else "neutral"


def language_windows(log):
    """the play_lang window count the run's loaders and learner logged (train.max_annotations)."""
    try:
        with open(log, errors="replace") as f:
            found = re.findall(r"play_lang \((?:[a-z_]+, )?(\d+) windows\)", f.read())
    except OSError:
        return None
    return int(found[-1]) if found else None


def read_cells(path):
    cells = []
    try:
        with open(path) as f:
            for no, line in enumerate(f, 1):
                parts = line.rstrip("\n").split("\t")
                if len(parts) != len(Cell._fields):
                    fail(f"{path}:{no}: {len(parts)} fields, expected {len(Cell._fields)}")
                cells.append(Cell(*parts))
    except (OSError, UnicodeDecodeError) as e:
        fail(f"{path}: cannot read ({e})")
    return cells


# ---- formatting

def pct(r):
    return f"{100 * r.rate:.1f}% [{100 * r.lo:.1f}, {100 * r.hi:.1f}]"


def paper(v):
    return f"{v[0]:.1f}% ± {v[1]:.1f}" if v else "—"


def over_seeds(per_seed):
    """'**mean**' of the seeds run, then each seed's rate and interval ('not run' where missing)."""
    got = [r for _, r in per_seed if r is not None]
    if not got:
        return "not run"
    parts = [f"s{s}: {pct(r) if r else 'not run'}" for s, r in per_seed]
    if len(per_seed) == 1:
        return pct(got[0])
    mean = sum(r.rate for r in got) / len(got)
    return f"**{100 * mean:.1f}%** (mean of {len(got)}; " + "; ".join(parts) + ")"


def table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out) + "\n"


# ---- the sections

def by_label(cells, group):
    """label -> [cell], in the order of the cells."""
    out = {}
    for c in cells:
        if c.group == group:
            out.setdefault(c.label, []).append(c)
    return out


def table1(cells):
    methods = by_label(cells, "table1")
    rows, every = [], []
    for label, cs in methods.items():
        sums = [(c.seed, summary_rows(c.results)) for c in cs]

        def rate(name):
            return [(seed, (rows_of or {}).get(name)) for seed, rows_of in sums]

        m18, c4 = PAPER_STATES.get(label, (None, None))
        px = PAPER_PIXELS.get(label)
        note = f" (pixels: {paper(px[0])} / {paper(px[1])})" if label not in PAPER_STATES and px else ""
        seeds = ", ".join(c.seed for c in cs)
        rows.append([f"{label} (`{CONFIGS.get(label, '?')}`)", seeds, over_seeds(rate("Multi-18 (test)")),
                     paper(m18) + note, over_seeds(rate("Chain-4")), paper(c4)])
        every.append([label] + [mean_only(rate(name)) for name in ROWS])
    text = ("## Table 1: the methods (paper Table 1, state inputs)\n\n"
            "Ours: the standard benchmark (evaluator/README.md: eval seeds 100/303/404/505/606, Multi-18 with "
            "10 episodes per task and seed, Chain-N by the paper's protocol), 95% intervals (Wilson over "
            "episodes; Chain-N a bootstrap over sequences) of each training seed, bold the mean over seeds. "
            "The paper: its Table 1's state-input rows, ± its confidence interval over 3 training seeds; its "
            "models are the 2048-unit LMP on the 7-hour play set, ours the `cpu` config's (goal encoders "
            "and prior 512 units wide, 256-unit LSTMs) on 4 hours of scripted play, 36,000 steps.\n\n")
    text += table(["method (config)", "training seeds", "Multi-18, ours", "Multi-18, paper (states)",
                   "Chain-4, ours", "Chain-4, paper (states)"], rows)
    text += "\nEvery row of the standard benchmark, mean over the training seeds run:\n\n"
    text += table(["method"] + ROWS, every)
    return text


def mean_only(per_seed):
    got = [r for _, r in per_seed if r is not None]
    if not got:
        return "—"
    return f"{100 * sum(r.rate for r in got) / len(got):.1f}%" + (f" ({len(got)} seeds)" if len(got) > 1 else "")


def table2(cells):
    rows = []
    for label, cs in by_label(cells, "ood").items():
        ood = [(c.seed, multi18_rate(c.results)) for c in cs]
        test = [(c.seed, (summary_rows(c.base) or {}).get("Multi-18 (test)")) for c in cs]
        rows.append([label, ", ".join(c.seed for c in cs), over_seeds(test), over_seeds(ood), paper(PAPER_OOD.get(label))])
    text = ("## Table 2: synonyms outside the training grammar (paper Table 2, OOD-syn)\n\n"
            "Multi-18 of each training seed's checkpoint with the `ood_syn` instructions (lang/: every test "
            "instruction with words swapped for synonyms the training phrasings never use), 10 episodes per "
            "task over the five eval seeds, Wilson intervals; beside it the same checkpoint's standard "
            "Multi-18 (test instructions, the same start states). The paper: ± over 3 training seeds; its "
            "OOD-16-lang column (16 languages) is not run here.\n\n")
    return text + table(["method", "training seeds", "Multi-18, test instructions", "Multi-18, OOD-syn, ours",
                         "OOD-syn, paper"], rows)


def fig15(cells):
    rows = []
    lang = [c for c in cells if c.group == "lang"]
    everything = next((c for c in cells if c.name == "table1/cpu/s1"), None)
    for c in lang + ([everything] if everything else []):
        s = summary_rows(c.results) or {}
        count = "all" if c.group == "table1" else f"{int(c.variant):,}"
        seen = language_windows(c.log)
        rows.append([count, f"`{c.name}`", pct(s["Multi-18 (test)"]) if "Multi-18 (test)" in s else "not run",
                     pct(s["Chain-4"]) if "Chain-4" in s else "not run", f"{seen:,}" if seen else "—"])
    text = ("## Fig. 15: how much language (LangLfP, state inputs)\n\n"
            "`--set train.max_annotations=N` (replay/README.md \"How much language\"): LangLfP trained on N "
            "annotated windows of seed 1's annotation file, nested subsets (250 inside 1k inside 5k inside "
            "10k), one training seed each; \"all\" is Table 1's LangLfP seed 1. The last column is the "
            "`play_lang` window count the run logged. The paper gives this as a plot (Fig. 15, 3 seeds, "
            "pixels and states), no numbers; its text: for states, doubling 5k to 10k pairs adds little, "
            "and its whole language set is 10K annotated windows.\n\n")
    return text + table(["annotated windows", "cell", "Multi-18 (test)", "Chain-4", "play_lang windows (run log)"], rows)


def fig12(cells):
    rows = []
    for label, cs in by_label(cells, "starts").items():
        for c in cs:
            neutral = (summary_rows(c.base) or {}).get("Multi-18 (test)")
            after = multi18_rate(c.results, cell_starts(c))
            diff = f"{100 * (after.rate - neutral.rate):+.1f} points" if after and neutral else "—"
            rows.append([label, c.seed, pct(neutral) if neutral else "not run", pct(after) if after else "not run",
                         diff])
    text = ("## Fig. 12, our version: neutral starts against starts after another task (paper appendix, Fig. 12)\n\n"
            "Multi-18 (test instructions, 10 episodes per task over the five eval seeds) of the same "
            "checkpoint and episodes from the neutral start (the standard benchmark's row) and with `mcil "
            "eval --starts after_task` (evaluator/README.md \"Start states\"): the same scene after the "
            "scripted skill of another task valid there has run, the episode starting wherever that skill "
            "left the arm, as a Chain-N stage starts where the previous one ended. The paper compares "
            "neutral starts with a held-out demonstration's first state (a plot, no numbers): LangBC does "
            "well from the latter and collapses from neutral ones, LangLfP barely moves. Our scripted "
            "demonstrations all start at the neutral pose, so a demonstration's first state would be just "
            "another neutral start here; starting after another task is our version of a non-neutral "
            "start: one LangBC's demonstrations never show and LangLfP's play does.\n\n")
    return text + table(["method", "training seed", "neutral starts", "after-task starts", "after-task - neutral"],
                        rows)


def cell_list(cells):
    lines = ["## The cells\n",
             "Each with its command (from the repository root), results file and estimated wall time on the "
             "2-core box. Seed k > 1 of a method sets collect, train and model seed k and its own play, "
             "annotations and demos (`data/play-seedk`, `data/lang-seedk/annotations.bin`, "
             "`data/demos-seedk`); seed 1 is the default data (collect seed 1, train and model seed 0).\n"]
    for c in cells:
        status = "done" if os.path.exists(c.results) else "not run"
        lines.append(f"- `{c.name}` ({c.label}, training seed {c.seed}{', ' + c.variant if c.variant else ''}; "
                     f"{status}, ~{c.minutes} min): `{c.command}` → `{c.results}`")
        lines.extend(cell_detail(c))
    return "\n".join(lines) + "\n"


def cell_detail(c):
    if c.group in ("table1", "lang"):
        j = load_json(c.results)
        if not j:
            return []
        rows = summary_rows(c.results)
        got = "; ".join(f"{name} {pct(rows[name])}" for name in ROWS if name in rows)
        return [f"  - checkpoint `{j.get('checkpoint', '?')}` (step {j.get('step', '?')}, method "
                f"{j.get('method', '?')}, benchmark {j.get('seconds', '?')} s): {got}"]
    r = multi18_rate(c.results, cell_starts(c))
    return [f"  - Multi-18 {pct(r)} ({r.ok}/{r.n})"] if r else []


def git_version():
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown commit"
    return f"commit {head}" + (" with uncommitted changes" if dirty else "")


def write_page(cells_path, out, invocation, charts):
    cells = read_cells(cells_path)
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    parts = [f"# The paper's tables, reproduced\n\n"
             f"Generated by `{invocation}` at {now} ({git_version()}): do not edit by hand, rerun the "
             f"script (docs/results.md). \"not run\" marks a cell whose results do not exist yet.\n",
             table1(cells), table2(cells), fig15(cells), fig12(cells)]
    if charts:
        parts.append("## Charts\n\n" + "\n".join(f"![{os.path.basename(p)}]({os.path.relpath(p, os.path.dirname(out) or '.')})"
                                                for p in charts) + "\n")
    parts.append(cell_list(cells))
    tmp = out + ".part"
    os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
    with open(tmp, "w") as f:
        f.write("\n".join(parts))
    os.replace(tmp, out)
    print(f"paper_tables: wrote {out}")


def main(argv):
    if len(argv) >= 2 and argv[0] == "checkpoint":
        j = load_json(argv[1])
        if j is None:
            fail(f"{argv[1]}: no such summary (its training cell has not finished)")
        if not isinstance(j, dict) or not isinstance(j.get("checkpoint"), str):
            fail(f"{argv[1]}: not a benchmark summary of mcil eval (no \"checkpoint\")")
        print(j["checkpoint"])
    elif len(argv) == 3 and argv[0] == "finished":
        j = load_json(argv[1])
        if j is None:
            return 1
        try:
            step = int(j.get("step", 0))
        except (AttributeError, TypeError, ValueError):
            fail(f"{argv[1]}: not a benchmark summary of mcil eval (no whole \"step\")")
        if step < int(argv[2]):
            print(f"paper_tables: {argv[1]} is of step {j.get('step')}, not {argv[2]}: the cell runs again "
                  "(mcil run resumes the training)", file=sys.stderr)
            return 1
    elif len(argv) >= 4 and argv[0] == "write":
        write_page(argv[1], argv[2], argv[3], argv[4:])
    else:
        fail("usage: checkpoint SUMMARY | finished SUMMARY STEPS | write CELLS.tsv OUT.md INVOCATION [CHART ...]")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
