#!/usr/bin/python3
"""PyTorch training throughput of the same MCIL model as bench/model/bench_model_train.cc:
the reference network of tests/model/torch_reference.py, the same sizes, full-length windows,
two context datasets (goal obs + scratch language), one step = forward, backward,
clip_grad_norm_, Adam. Prints one line like the C++ benchmark.

  torch_bench.py --size cpu|paper --obs state|pixels [--iters N] [--warmup N] [--threads 2] [--batch B]
(--batch: sequences per dataset instead of the config's, e.g. a smaller paper-size run)
"""
import argparse
import os
import sys
import time

import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tests", "model"))
import torch_reference as ref  # noqa: E402

SIZES = {
    # configs/cpu.pbtxt and configs/paper.pbtxt (model + train.batch_sequences, window_max 32)
    "cpu": dict(mlp_hidden=512, rnn_hidden=256, plan_dim=32, posterior_layers=1, prior_layers=3, policy_layers=1,
                vocab_size=512, B=32),
    "paper": dict(mlp_hidden=2048, rnn_hidden=2048, plan_dim=256, posterior_layers=2, prior_layers=4,
                  policy_layers=2, vocab_size=8000, B=64),
}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", default="cpu", choices=SIZES)
    ap.add_argument("--obs", default="state", choices=["state", "pixels"])
    ap.add_argument("--iters", type=int, default=10)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--batch", type=int, default=0, help="sequences per dataset (0: the config's)")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    s = dict(SIZES[a.size])
    B, T, L, S = s.pop("B"), 32, 8, 64
    if a.batch > 0:
        B = a.batch
    c = dict(obs=a.obs, image_size=S, goal_dim=32, token_embed_dim=8, pretrained_dim=512, mixtures=10,
             action_bins=256, beta=0.01, goal_layers=2, num_tasks=18, encoders=["obs", "lang_scratch"], **s)
    m = ref.MCIL(c)
    opt = torch.optim.Adam(m.parameters(), lr=2e-4)
    g = torch.Generator().manual_seed(5)

    def batch(goal):
        d = {"goal": goal, "lengths": torch.full((B,), T, dtype=torch.long),
             "actions": torch.randint(0, 256, (B, T, 8), generator=g)}
        if a.obs == "pixels":
            d["pixels"] = torch.randint(0, 256, (B, T, S, S, 3), generator=g, dtype=torch.uint8)
            d["proprio"] = torch.randn(B, T, 8, generator=g)
        else:
            d["states"] = torch.randn(B, T, 19, generator=g)
        if goal == "obs":
            if a.obs == "pixels":
                d["goal_pixels"], d["goal_proprio"] = d["pixels"][:, -1].clone(), d["proprio"][:, -1].clone()
            else:
                d["goal_states"] = d["states"][:, -1].clone()
        else:
            d["tokens"] = torch.randint(0, c["vocab_size"], (B, L), generator=g)
            d["token_lengths"] = torch.full((B,), L, dtype=torch.long)
        return d

    ds = [batch("obs"), batch("lang_scratch")]

    def step():
        eps = [torch.randn(B, c["plan_dim"], generator=g) for _ in ds]
        opt.zero_grad(set_to_none=False)
        total, _ = m.mcil_loss(ds, eps)
        total.backward()
        torch.nn.utils.clip_grad_norm_(m.parameters(), 1.0)
        opt.step()
        return total.item()

    for _ in range(a.warmup):
        step()
    t0 = time.perf_counter()
    loss = 0.0
    for _ in range(a.iters):
        loss = step()
    sec = (time.perf_counter() - t0) / a.iters
    n = sum(p.numel() for p in m.parameters())
    print(f"torch size={a.size} obs={a.obs} B={B} T={T} datasets=2 params={n} step_s={sec:.4f} "
          f"frames_per_s={2 * B * T / sec:.1f} loss={loss:.3f} threads={torch.get_num_threads()}")


if __name__ == "__main__":
    main()
