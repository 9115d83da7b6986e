"""pytest suite of the mcil Python module (python/README.md), run by ctest as python_mcil.

ctest sets PYTHONPATH to the module's folder and MCIL_BIN to the mcil binary; by hand:
    PYTHONPATH=build/python MCIL_BIN=build/mcil /usr/bin/python3 -m pytest -q python/tests
The checkpoint, shards, annotations and results the tests read are made with the binary.
"""
import gc
import json
import os
import pathlib
import re
import subprocess
import sys

import numpy as np
import pytest

import mcil

REPO = pathlib.Path(__file__).resolve().parents[2]


def mcil_bin():
    path = os.environ.get("MCIL_BIN") or str(REPO / "build" / "mcil")
    if not os.access(path, os.X_OK):
        pytest.skip(f"no mcil binary at {path} (set MCIL_BIN)")
    return path


def run(args, cwd):
    r = subprocess.run([mcil_bin()] + [str(a) for a in args], cwd=cwd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, f"mcil {' '.join(map(str, args))} failed:\n{r.stdout}\n{r.stderr}"
    return r


@pytest.fixture(scope="session")
def untrained(tmp_path_factory):
    """a small untrained checkpoint and the results file of its one-episode evaluation."""
    d = tmp_path_factory.mktemp("ckpt")
    ckpt, results = d / "untrained.ckpt", d / "results.jsonl"
    run(["eval", "--untrained", ckpt, "--episodes-per-task", "1", "--tasks", "push_red", "--evaluators", "1",
         "--set", "eval.stage_timeout_steps=5", "--set", "model.mlp_hidden=16", "--set", "model.rnn_hidden=16",
         "--set", "model.plan_dim=4", "--set", "model.goal_dim=4", "--results", results], cwd=d)
    assert ckpt.exists() and results.exists()
    return ckpt, results


@pytest.fixture(scope="session")
def play(tmp_path_factory):
    """a small play directory (one shard) and an annotation file over it."""
    d = tmp_path_factory.mktemp("play")
    run(["collect", "--out", d / "play", "--hours", "0.01", "--actors", "1", "--seed", "3"], cwd=d)
    run(["annotate", "--play", d / "play", "--out", d / "ann.bin", "--count", "20"], cwd=d)
    shards = sorted((d / "play").glob("*.shard"))
    assert shards, "collect wrote no shard"
    return shards, d / "ann.bin"


# ---- module ----

def test_module_constants():
    assert mcil.STATE_DIM == 19 and mcil.ACTION_DIM == 8
    assert len(mcil.TASKS) == 18 and "push_red" in mcil.TASKS and "open_drawer" in mcil.TASKS


# ---- Env ----

def test_env_reset_and_step_shapes():
    env = mcil.Env(config="cpu", seed=0)
    obs, info = env.reset()
    assert obs.shape == (19,) and obs.dtype == np.float32
    assert info["events"] == [] and info["steps"] == 0 and info["seed"] == 0 and info["task"] is None
    assert isinstance(info["lights"], int) and isinstance(info["scene_lost"], bool)
    obs2, reward, terminated, truncated, info = env.step(obs[:8])  # hold the gripper where it is
    assert obs2.shape == (19,) and obs2.dtype == np.float32
    assert isinstance(reward, float) and reward == 0.0
    assert isinstance(terminated, bool) and isinstance(truncated, bool) and not truncated
    assert isinstance(info["events"], list) and info["steps"] == 1 and env.steps == 1
    assert np.array_equal(env.state(), obs2)
    # a plain list and float64 convert; reset() without a seed takes the next one
    env.step([0.0] * 8)
    env.step(np.zeros(8, dtype=np.float64))
    _, info = env.reset()
    assert info["seed"] == 1 and info["steps"] == 0


def test_env_spaces_and_bounds():
    env = mcil.Env(seed=3)
    a, o = env.action_space, env.observation_space
    assert a["shape"] == (8,) and o["shape"] == (19,)
    assert a["low"].dtype == np.float32 and a["high"].shape == (8,) and o["low"].shape == (19,)
    assert np.all(a["low"] < a["high"]) and np.all(o["low"] < o["high"])
    assert np.allclose(o["low"][:8], a["low"]) and np.allclose(o["high"][:8], a["high"])
    rng = np.random.default_rng(0)
    obs, _ = env.reset()
    finite = np.isfinite(o["low"]) & np.isfinite(o["high"])
    tol = np.where(finite, 0.5 * (o["high"] - o["low"]) + 0.005, 0.0)
    for _ in range(40):
        # out-of-range actions are clipped to the action range by the simulator
        action = rng.uniform(a["low"] - 0.5, a["high"] + 0.5).astype(np.float32)
        obs, *_ = env.step(action)
        assert np.all(np.isfinite(obs))
        # MuJoCo's joint limits are soft: random commands push the fingers 30% past theirs
        assert np.all(obs[finite] >= (o["low"] - tol)[finite]) and np.all(obs[finite] <= (o["high"] + tol)[finite])


def test_env_is_deterministic_in_its_seed():
    a, _ = mcil.Env(seed=5).reset()
    env = mcil.Env(seed=0)
    b, _ = env.reset(seed=5)
    c, _ = env.reset(seed=6)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_env_render():
    env = mcil.Env(seed=1)
    env.reset()
    img = env.render(64)
    assert img.shape == (64, 64, 3) and img.dtype == np.uint8
    assert img.std() > 0  # not a blank frame
    assert env.render(size=32).shape == (32, 32, 3)
    with pytest.raises(ValueError, match="size"):
        env.render(0)


def test_env_task_event_fires_with_the_scripted_skill():
    env = mcil.Env(seed=1, task="push_red")
    assert env.task == "push_red" and env.max_steps == 240
    obs, info = env.reset()
    assert info["task"] == "push_red"
    skill = mcil.ScriptedSkill("push_red", seed=1, speed=2.0)
    seen, total = [], 0.0
    for _ in range(300):
        obs, reward, terminated, truncated, info = env.step(skill.act(obs))
        assert all(t in mcil.TASKS for t in info["events"])
        seen += info["events"]
        total += reward
        if terminated or truncated:
            break
    assert "push_red" in seen, seen
    assert terminated and not truncated and info["success"] is True and total == 1.0


def test_env_errors():
    env = mcil.Env()
    with pytest.raises(ValueError, match=r"step: action must have shape \(8,\), got \(3,\)"):
        env.step([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="unknown task 'fly'"):
        mcil.Env(task="fly")
    with pytest.raises(mcil.ConfigError, match="no-such-config"):
        mcil.Env(config="no-such-config")
    assert issubclass(mcil.ConfigError, RuntimeError)


# ---- Policy ----

def test_policy_acts_on_instruction_goal_state_and_keeps_its_goal(untrained):
    ckpt, _ = untrained
    policy = mcil.Policy.load(str(ckpt))
    assert policy.path == str(ckpt) and policy.step == 0 and policy.method == "lang"
    assert "lang_scratch" in policy.goal_kinds and not policy.pixels
    assert "mlp_hidden: 16" in policy.config
    env = mcil.Env(seed=2)
    obs, _ = env.reset()
    low, high = env.action_space["low"], env.action_space["high"]
    with pytest.raises(ValueError, match="no goal yet"):
        policy.act(obs)
    for _ in range(5):
        a = policy.act(obs, instruction="push the red button")
        assert a.shape == (8,) and a.dtype == np.float32 and np.all(np.isfinite(a))
        assert np.all(a >= low - 1e-4) and np.all(a <= high + 1e-4)
        obs, *_ = env.step(a)
    assert policy.act(obs).shape == (8,)  # the goal is kept
    goal, _ = mcil.Env(seed=9).reset()
    assert policy.act(obs, goal_state=goal).shape == (8,)
    policy.reset()
    assert policy.act(obs).shape == (8,)


def test_policy_reset_with_a_seed_repeats_the_episode(untrained):
    ckpt, _ = untrained
    policy = mcil.Policy.load(str(ckpt))

    def episode(seed):
        policy.reset(seed=seed)
        env = mcil.Env(seed=4)
        obs, _ = env.reset()
        actions = []
        for _ in range(12):
            a = policy.act(obs, instruction="open the drawer")
            actions.append(a)
            obs, *_ = env.step(a)
        return np.stack(actions)

    first = episode(7)
    episode(8)  # another episode between must not change what seed 7 does
    assert np.array_equal(episode(7), first)


def test_policy_errors(untrained, tmp_path):
    ckpt, _ = untrained
    policy = mcil.Policy.load(str(ckpt))
    obs = mcil.Env().state()
    with pytest.raises(ValueError, match="one goal"):
        policy.act(obs, instruction="open the drawer", goal_state=obs)
    with pytest.raises(ValueError, match=r"act: obs must have shape \(19,\)"):
        policy.act(obs[:8], instruction="open the drawer")
    with pytest.raises(ValueError, match=r"act: goal_state must have shape \(19,\)"):
        policy.act(obs, goal_state=np.zeros(5))
    with pytest.raises(ValueError, match="task id"):
        policy.act(obs, task="open_drawer")
    bad = tmp_path / "garbage.ckpt"
    bad.write_bytes(b"this is not a checkpoint at all")
    with pytest.raises(mcil.ModelFileError, match="not an mcil checkpoint") as e:
        mcil.Policy.load(str(bad))
    assert str(bad) in str(e.value) and isinstance(e.value, RuntimeError)
    with pytest.raises(mcil.ModelFileError, match="cannot read"):
        mcil.Policy.load(str(tmp_path / "missing.ckpt"))
    truncated = tmp_path / "truncated.ckpt"
    truncated.write_bytes(ckpt.read_bytes()[:100])
    with pytest.raises(mcil.ModelFileError, match=re.escape(str(truncated))):
        mcil.Policy.load(str(truncated))


def test_example_script_saves_frames(untrained, tmp_path):
    ckpt, _ = untrained
    out = tmp_path / "frames"
    script = REPO / "python" / "examples" / "follow_instruction.py"
    r = subprocess.run([sys.executable, str(script), str(ckpt), "open the drawer", "--steps", "12", "--every", "4",
                        "--size", "48", "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    frames = sorted(out.glob("frame_*.png"))
    assert [f.name for f in frames] == [f"frame_{t:06d}.png" for t in (0, 4, 8, 12)]
    assert all(f.read_bytes().startswith(b"\x89PNG\r\n\x1a\n") for f in frames)


# ---- shards and annotations ----

def test_read_shard_zero_copy(play):
    shards, _ = play
    d = mcil.read_shard(str(shards[0]))
    states, actions = d["states"], d["actions"]
    T = d["header"]["frames"]
    assert T > 0 and states.shape == (T, 19) and actions.shape == (T, 8)
    assert states.dtype == np.float32 and actions.dtype == np.float32 and "pixels" not in d
    # views of the memory-mapped file: read-only, not owning their memory
    assert not states.flags.writeable and not states.flags.owndata and states.base is not None
    with pytest.raises(ValueError):
        states[0, 0] = 1.0
    assert sum(e["frames"] for e in d["episodes"]) == T
    e0 = d["episodes"][0]
    assert e0["frame_begin"] == 0 and e0["final_state"].shape == (19,)
    for ev in (ev for e in d["episodes"] for ev in e["events"]):
        assert set(ev) == {"frame", "start_frame", "task"} and ev["task"] in mcil.TASKS
    assert d["header"]["state_dim"] == 19 and d["header"]["action_dim"] == 8 and d["header"]["image_size"] == 0
    assert d["path"] == str(shards[0])
    assert np.all(np.isfinite(states))
    # the arrays keep the file mapped after the dict is gone
    kept = d["states"]
    del d, states, actions
    gc.collect()
    assert kept.shape == (T, 19) and np.isfinite(kept.sum())
    assert np.array_equal(mcil.read_shard(str(shards[0]), verify="full")["states"], kept)
    with pytest.raises(ValueError, match="verify"):
        mcil.read_shard(str(shards[0]), verify="some")


def test_damaged_shard_raises_with_its_name(play, tmp_path):
    shards, _ = play
    data = shards[0].read_bytes()
    cut = tmp_path / "cut.shard"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(mcil.ShardError, match=re.escape(str(cut))):
        mcil.read_shard(str(cut))
    foreign = tmp_path / "foreign.shard"
    foreign.write_bytes(b"\0" * 4096)
    with pytest.raises(mcil.ShardError, match=re.escape(str(foreign))):
        mcil.read_shard(str(foreign))
    assert issubclass(mcil.ShardError, RuntimeError)


def test_read_annotations(play):
    shards, ann = play
    a = mcil.read_annotations(str(ann))
    cols = a["annotations"]
    n = len(cols["instruction"])
    assert n > 0
    for k in ("shard", "episode", "start", "length"):
        assert cols[k].dtype == np.int32 and cols[k].shape == (n,)
    assert len(cols["label"]) == n and all(isinstance(s, str) and s for s in cols["instruction"])
    assert np.all(cols["length"] > 0) and np.all(cols["start"] >= 0)
    assert np.all((cols["shard"] >= 0) & (cols["shard"] < len(a["shards"])))
    assert {s["name"] for s in a["shards"]} <= {p.name for p in shards}


def test_damaged_annotations_raise_with_their_name(play, tmp_path):
    _, ann = play
    data = bytearray(ann.read_bytes())
    data[len(data) // 2] ^= 0xFF  # a flipped byte in the payload: the checksum no longer holds
    bad = tmp_path / "bad.bin"
    bad.write_bytes(bytes(data))
    with pytest.raises(mcil.AnnotationError, match=re.escape(str(bad))):
        mcil.read_annotations(str(bad))


# ---- results ----

def test_eval_results_of_an_eval_run(untrained):
    _, results = untrained
    rows = mcil.eval_results(str(results))
    assert len(rows) == 1
    r = rows[0]
    assert r["kind"] == "multi" and r["tasks"] == ["push_red"] and r["method"] == "lang"
    assert len(r["success"]) == 1 and isinstance(r["success"][0], bool) and isinstance(r["steps"][0], int)


def test_eval_results_hand_written(tmp_path):
    lines = [
        {"format": 1, "method": "lang", "kind": "multi", "tasks": ["open_drawer"], "instructions": ["open the drawer"],
         "success": [True], "valid": [True], "steps": [57], "seed": 7, "episode": 0, "evaluator": 1,
         "param_step": 1200, "param_version": "a.ckpt", "instruction_set": "test", "eval_seed": 100},
        {"format": 1, "method": "lang", "kind": "chain", "tasks": ["open_drawer", "push_red"],
         "instructions": ["open the drawer", "push red"], "success": [True, False], "valid": [True, True],
         "steps": [40, 240], "seed": 8, "episode": 1, "chain_protocol": "paper"},
        {"format": 1, "method": "lang", "kind": "multi", "tasks": ["push_red"], "success": [True], "episode": 3,
         "starts": "after_task"},
        {"format": 1, "lost": True, "episode": 2, "method": "lang", "kind": "multi", "tasks": ["knock"]},
    ]
    path = tmp_path / "results.jsonl"
    path.write_text("".join(json.dumps(x) + "\n" for x in lines))
    rows = mcil.eval_results(str(path))
    assert len(rows) == 4
    a, b, d, c = rows
    assert a["success"] == [True] and a["steps"] == [57] and a["param_step"] == 1200 and a["evaluator"] == 1
    assert a["instruction_set"] == "test" and a["eval_seed"] == 100 and a["chain_protocol"] is None
    assert a["starts"] == "neutral" and d["starts"] == "after_task"  # no field: neutral
    assert b["kind"] == "chain" and b["tasks"] == ["open_drawer", "push_red"] and b["success"] == [True, False]
    assert b["chain_protocol"] == "paper" and b["seed"] == 8
    assert c["lost"] is True and c["success"] == []
    # rows are plain dicts of plain values: a per-task success rate without pandas
    done = [r for r in rows if not r["lost"] and r["kind"] == "multi"]
    assert sum(r["success"][0] for r in done) / len(done) == 1.0


def test_eval_results_damaged_line_names_file_and_line(tmp_path):
    path = tmp_path / "bad.jsonl"
    good = {"format": 1, "method": "lang", "kind": "multi", "tasks": ["knock"], "success": [False], "episode": 0}
    path.write_text(json.dumps(good) + "\n{not json\n")
    with pytest.raises(RuntimeError, match=re.escape(f"{path}:2")):
        mcil.eval_results(str(path))
    with pytest.raises(RuntimeError):
        mcil.eval_results(str(tmp_path / "missing.jsonl"))
