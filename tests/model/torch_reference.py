#!/usr/bin/python3
"""PyTorch reference of mcil's multicontext Latent Motor Plans model (model/README.md).

Written independently of the C++ code from the same description, with torch's own modules
(nn.Linear, nn.Conv2d, nn.LSTM with packed sequences, nn.Embedding) and the formulas of the
discretized logistic mixture and the Gaussian KL written out here.

Usage:
  torch_reference.py IN OUT      read weights + batches (+ plan noise) from IN (written by
                                 tests/model/torch_reference_test.cc), compute the MCIL loss
                                 and every gradient, write them to OUT.
The module is also imported by bench/model/torch_bench.py.

Exchange file format (little-endian):
  b"MCILTREF" | uint32 version (1) | uint32 json_len | json | raw data
  json: {"config": {...}, "datasets": [{"goal": ...}], "tensors": [{"name", "dtype", "shape",
  "offset"}]}; dtype is "f64", "i32" or "u8"; offsets are bytes from the start of raw data.
Parameters are stored in mcil's layout (nn/layers.h); `ParamMap` converts to torch's.
"""
import json
import math
import struct
import sys

import numpy as np
import torch
import torch.nn as tnn
import torch.nn.functional as F

MAGIC = b"MCILTREF"
VERSION = 1
STATE_DIM, PROPRIO_DIM, ACTION_DIM = 19, 8, 8
STD_MIN = 1e-4  # plan std = softplus(raw) + STD_MIN (model/README.md)
LOG_SCALE_MIN = -7.0  # logistic log-scale clamp (PixelCNN++)


def read_exchange(path):
    with open(path, "rb") as f:
        data = f.read()
    if data[:8] != MAGIC:
        raise ValueError(f"{path}: not an mcil torch-reference file (bad magic)")
    version, jlen = struct.unpack("<II", data[8:16])
    if version != VERSION:
        raise ValueError(f"{path}: version {version}, this script reads {VERSION}")
    meta = json.loads(data[16:16 + jlen].decode())
    raw = data[16 + jlen:]
    tensors = {}
    for t in meta["tensors"]:
        dt = {"f64": np.float64, "i32": np.int32, "u8": np.uint8}[t["dtype"]]
        n = int(np.prod(t["shape"])) if t["shape"] else 1
        a = np.frombuffer(raw, dtype=dt, count=n, offset=t["offset"]).reshape(t["shape"])
        tensors[t["name"]] = a.copy()
    return meta, tensors


def write_exchange(path, meta, tensors):
    entries, blobs, off = [], [], 0
    for name, a in tensors.items():
        a = np.ascontiguousarray(a, dtype=np.float64)
        entries.append({"name": name, "dtype": "f64", "shape": list(a.shape), "offset": off})
        b = a.tobytes()
        blobs.append(b)
        off += len(b)
    meta = dict(meta)
    meta["tensors"] = entries
    j = json.dumps(meta).encode()
    with open(path, "wb") as f:
        f.write(MAGIC + struct.pack("<II", VERSION, len(j)) + j + b"".join(blobs))


def mlp(sizes):
    """Linear-ReLU-...-Linear; no ReLU after the last layer."""
    layers = []
    for i in range(len(sizes) - 1):
        layers.append(tnn.Linear(sizes[i], sizes[i + 1]))
        if i + 2 < len(sizes):
            layers.append(tnn.ReLU())
    return tnn.Sequential(*layers)


def linears(seq):
    return [m for m in seq if isinstance(m, tnn.Linear)]


class SpatialSoftmax(tnn.Module):
    """per channel: softmax over the H*W positions, then the expected (x, y) in [-1, 1].
    output [N, 2C] ordered (x_0, y_0, x_1, y_1, ...)."""

    def forward(self, x):  # x [N, C, H, W]
        n, c, h, w = x.shape
        p = F.softmax(x.reshape(n, c, h * w), dim=-1).reshape(n, c, h, w)
        xs = torch.linspace(-1, 1, w, dtype=x.dtype)
        ys = torch.linspace(-1, 1, h, dtype=x.dtype)
        ex = (p.sum(2) * xs).sum(-1)  # [N, C]
        ey = (p.sum(3) * ys).sum(-1)
        return torch.stack([ex, ey], dim=-1).reshape(n, 2 * c)


def conv_out(s, k, st):
    return (s - k) // st + 1


class MCIL(tnn.Module):
    def __init__(self, c):
        super().__init__()
        self.c = c
        self.pixels = c["obs"] == "pixels"
        S = 64 + PROPRIO_DIM if self.pixels else STATE_DIM
        self.S = S
        Hm, Hr, P, G = c["mlp_hidden"], c["rnn_hidden"], c["plan_dim"], c["goal_dim"]
        norm_dim = PROPRIO_DIM if self.pixels else STATE_DIM
        self.register_buffer("obs_mean", torch.zeros(norm_dim))
        self.register_buffer("obs_std", torch.ones(norm_dim))
        if self.pixels:
            self.conv1 = tnn.Conv2d(3, 32, 8, 4)
            self.conv2 = tnn.Conv2d(32, 64, 4, 2)
            self.conv3 = tnn.Conv2d(64, 64, 3, 1)
            self.ssm = SpatialSoftmax()
            self.vfc1 = tnn.Linear(128, 512)
            self.vfc2 = tnn.Linear(512, 64)
        enc = set(c["encoders"])
        gl = c["goal_layers"]
        if "obs" in enc:
            self.goal_obs = mlp([S] + [Hm] * gl + [G])
        if "lang_scratch" in enc:
            self.tok_embed = tnn.Embedding(c["vocab_size"], c["token_embed_dim"])
            self.goal_lang = mlp([c["token_embed_dim"]] + [Hm] * gl + [G])
        if "lang_pretrained" in enc:
            self.goal_pre = mlp([c["pretrained_dim"]] + [Hm] * gl + [G])
        if "task_id" in enc:
            self.task_embed = tnn.Embedding(c["num_tasks"], G)
        Hq = c.get("posterior_hidden") or Hr
        self.post = tnn.LSTM(S + ACTION_DIM, Hq, c["posterior_layers"], batch_first=True, bidirectional=True)
        self.post_out = tnn.Linear(2 * Hq, 2 * P)
        self.prior = mlp([S + G] + [Hm] * c["prior_layers"] + [2 * P])
        self.policy = tnn.LSTM(S + G + P, Hr, c["policy_layers"], batch_first=True)
        self.policy_out = tnn.Linear(Hr, ACTION_DIM * 3 * c["mixtures"])

    # ---- perception: raw obs -> [N, S]
    def perceive_state(self, s):
        return (s - self.obs_mean) / self.obs_std

    def perceive_pixels(self, img, proprio):  # img [N, S, S, 3] uint8
        x = img.to(self.obs_mean.dtype).permute(0, 3, 1, 2) / 255.0
        x = F.relu(self.conv1(x))
        x = F.relu(self.conv2(x))
        x = F.relu(self.conv3(x))
        x = self.ssm(x)
        x = F.relu(self.vfc1(x))
        x = self.vfc2(x)
        return torch.cat([x, (proprio - self.obs_mean) / self.obs_std], dim=-1)

    def goal(self, d):
        g = d["goal"]
        if g == "obs":
            if self.pixels:
                sg = self.perceive_pixels(d["goal_pixels"], d["goal_proprio"])
            else:
                sg = self.perceive_state(d["goal_states"])
            return self.goal_obs(sg)
        if g == "lang_scratch":
            tok, lens = d["tokens"], d["token_lengths"]
            B, L = tok.shape
            mask = (torch.arange(L)[None, :] < lens[:, None]).to(self.obs_mean.dtype)
            e = self.tok_embed(tok.clamp(min=0))  # [B, L, E]
            pooled = (e * mask[..., None]).sum(1) / lens[:, None].to(e.dtype)
            return self.goal_lang(pooled)
        if g == "lang_pretrained":
            return self.goal_pre(d["lang_embed"])
        if g == "task_id":
            return self.task_embed(d["task_ids"])
        raise ValueError(g)

    def gaussian(self, raw):
        P = self.c["plan_dim"]
        return raw[:, :P], F.softplus(raw[:, P:]) + STD_MIN

    def loss(self, d, eps):
        """one dataset's LMP loss -> (nll, kl); d holds torch tensors."""
        c = self.c
        B, T = d["actions"].shape[:2]
        lens = d["lengths"]
        if self.pixels:
            s = self.perceive_pixels(d["pixels"].reshape(B * T, *d["pixels"].shape[2:]),
                                     d["proprio"].reshape(B * T, PROPRIO_DIM)).reshape(B, T, -1)
        else:
            s = self.perceive_state(d["states"])
        z = self.goal(d)  # [B, G]
        a = 2.0 * d["actions"].to(s.dtype) / (c["action_bins"] - 1) - 1.0  # [B, T, 8] in [-1, 1]
        # posterior q(z_p | s, a): bidirectional LSTM over the valid steps only
        packed = tnn.utils.rnn.pack_padded_sequence(torch.cat([s, a], -1), lens.cpu(), batch_first=True,
                                                    enforce_sorted=False)
        _, (h_n, _) = self.post(packed)
        hq = torch.cat([h_n[-2], h_n[-1]], dim=-1)  # last layer: forward at len-1, backward at 0
        mu_q, sd_q = self.gaussian(self.post_out(hq))
        mu_p, sd_p = self.gaussian(self.prior(torch.cat([s[:, 0], z], -1)))
        zp = mu_q + sd_q * eps
        # KL(q || p) of diagonal Gaussians, summed over plan dims, mean over the batch
        kl = (torch.log(sd_p / sd_q) + (sd_q ** 2 + (mu_q - mu_p) ** 2) / (2 * sd_p ** 2) - 0.5).sum(-1).mean()
        x = torch.cat([s, z[:, None].expand(B, T, -1), zp[:, None].expand(B, T, -1)], -1)
        h, _ = self.policy(x)
        out = self.policy_out(h)  # [B, T, 8*3*M]
        logp = logistic_mixture_logp(out.reshape(B, T, ACTION_DIM, 3, c["mixtures"]), d["actions"],
                                     c["action_bins"])  # [B, T, 8]
        mask = (torch.arange(T)[None, :] < lens[:, None]).to(s.dtype)
        nll = -(logp.sum(-1) * mask).sum() / mask.sum()
        return nll, kl

    def mcil_loss(self, datasets, eps_list):
        terms = [self.loss(d, e) for d, e in zip(datasets, eps_list)]
        beta = self.c["beta"]
        total = sum(n + beta * k for n, k in terms) / len(terms)
        return total, terms


def logistic_mixture_logp(p, bins, K):
    """p [..., 3, M]: (logits, means, log_scales) per action dim; bins [...] int in [0, K).
    log-probability of each bin under the mixture of logistics discretized to K bins on [-1, 1],
    edge bins taking the tails (PixelCNN++)."""
    logits, mean, log_s = p[..., 0, :], p[..., 1, :], p[..., 2, :].clamp(min=LOG_SCALE_MIN)
    x = (2.0 * bins.to(p.dtype) / (K - 1) - 1.0)[..., None]
    inv_s = torch.exp(-log_s)
    half = 1.0 / (K - 1)
    plus_in = inv_s * (x - mean + half)
    min_in = inv_s * (x - mean - half)
    log_cdf_plus = plus_in - F.softplus(plus_in)  # log sigmoid(plus_in)
    log_one_minus_cdf_min = -F.softplus(min_in)
    cdf_delta = torch.sigmoid(plus_in) - torch.sigmoid(min_in)
    mid_in = inv_s * (x - mean)
    log_pdf_mid = mid_in - log_s - 2.0 * F.softplus(mid_in)
    inner = torch.where(cdf_delta > 1e-5, torch.log(cdf_delta.clamp(min=1e-12)), log_pdf_mid + math.log(2 * half))
    b = bins[..., None].expand_as(mean)
    logp = torch.where(b == 0, log_cdf_plus, torch.where(b == K - 1, log_one_minus_cdf_min, inner))
    return torch.logsumexp(logp + F.log_softmax(logits, dim=-1), dim=-1)


class ParamMap:
    """mcil parameter names/layouts <-> torch parameters. mcil's layouts (nn/layers.h):
    linear w [OC, C]; conv w [OC, KH, KW, C] (NHWC); LSTM w_ih [4H, C], w_hh [4H, H], b [4H]
    (one bias: torch's b_hh is held at zero; b's gradient is b_ih's); embeddings [V, E]."""

    def __init__(self, m):
        self.m = m
        self.entries = []  # (name, getter of torch tensor list, to_torch, from_torch_grad)
        c = m.c
        if m.pixels:
            for i, conv in enumerate([m.conv1, m.conv2, m.conv3], 1):
                self.conv(f"vision.conv{i}", conv)
            self.linear("vision.fc1", m.vfc1)
            self.linear("vision.fc2", m.vfc2)
        for key, attr in [("goal_obs", "goal_obs"), ("goal_lang", "goal_lang"), ("goal_pre", "goal_pre")]:
            if hasattr(m, attr):
                for i, lin in enumerate(linears(getattr(m, attr)), 1):
                    self.linear(f"{key}.fc{i}", lin)
        if hasattr(m, "tok_embed"):
            self.plain("goal_lang.embed", m.tok_embed.weight)
        if hasattr(m, "task_embed"):
            self.plain("goal_task.embed", m.task_embed.weight)
        for l in range(c["posterior_layers"]):
            self.lstm(f"posterior.l{l}.fwd", m.post, f"_l{l}")
            self.lstm(f"posterior.l{l}.bwd", m.post, f"_l{l}_reverse")
        self.linear("posterior.out", m.post_out)
        for i, lin in enumerate(linears(m.prior), 1):
            self.linear(f"prior.fc{i}", lin)
        for l in range(c["policy_layers"]):
            self.lstm(f"policy.l{l}", m.policy, f"_l{l}")
        self.linear("policy.out", m.policy_out)

    def plain(self, name, p):
        self.entries.append((name, p, lambda a: a, lambda: p.grad))

    def linear(self, name, lin):
        self.plain(name + ".w", lin.weight)
        self.plain(name + ".b", lin.bias)

    def conv(self, name, conv):
        w = conv.weight  # torch [OC, C, KH, KW]
        self.entries.append((name + ".w", w, lambda a: a.permute(0, 3, 1, 2), lambda: w.grad.permute(0, 2, 3, 1)))
        self.plain(name + ".b", conv.bias)

    def lstm(self, name, mod, sfx):
        wih, whh = getattr(mod, "weight_ih" + sfx), getattr(mod, "weight_hh" + sfx)
        bih, bhh = getattr(mod, "bias_ih" + sfx), getattr(mod, "bias_hh" + sfx)
        self.plain(name + ".w_ih", wih)
        self.plain(name + ".w_hh", whh)
        # mcil has one bias b = b_ih + b_hh: its gradient equals either of them
        self.entries.append((name + ".b", bih, lambda a: a, lambda: bih.grad))
        with torch.no_grad():
            bhh.zero_()

    def load(self, tensors, dtype):
        with torch.no_grad():
            for name, p, to_t, _ in self.entries:
                a = torch.from_numpy(tensors["param/" + name]).to(dtype)
                p.copy_(to_t(a))

    def grads(self):
        # a tensor no dataset reached (an encoder without a batch) has no .grad: zeros
        return {"grad/" + name: (g() if p.grad is not None else torch.zeros_like(p)).detach().numpy()
                for name, p, _, g in self.entries}


def dataset_tensors(tensors, k, goal, dtype):
    d = {"goal": goal}
    for key in ["lengths", "actions", "tokens", "token_lengths", "task_ids"]:
        if f"data/{k}/{key}" in tensors:
            d[key] = torch.from_numpy(tensors[f"data/{k}/{key}"]).long()
    for key in ["states", "proprio", "goal_states", "goal_proprio", "lang_embed"]:
        if f"data/{k}/{key}" in tensors:
            d[key] = torch.from_numpy(tensors[f"data/{k}/{key}"]).to(dtype)
    for key in ["pixels", "goal_pixels"]:
        if f"data/{k}/{key}" in tensors:
            d[key] = torch.from_numpy(tensors[f"data/{k}/{key}"])
    eps = torch.from_numpy(tensors[f"data/{k}/eps"]).to(dtype)
    return d, eps


def main(argv):
    if len(argv) != 3:
        print(__doc__, file=sys.stderr)
        return 2
    meta, tensors = read_exchange(argv[1])
    c = meta["config"]
    dtype = torch.float64 if c.get("dtype", "f64") == "f64" else torch.float32
    torch.set_num_threads(1)
    m = MCIL(c).to(dtype)
    pm = ParamMap(m)
    pm.load(tensors, dtype)
    with torch.no_grad():
        m.obs_mean.copy_(torch.from_numpy(tensors["param/norm.mean"]))
        m.obs_std.copy_(torch.from_numpy(tensors["param/norm.std"]))
    ds, eps = [], []
    for k, dm in enumerate(meta["datasets"]):
        d, e = dataset_tensors(tensors, k, dm["goal"], dtype)
        ds.append(d)
        eps.append(e)
    total, terms = m.mcil_loss(ds, eps)
    total.backward()
    out = {"loss": np.array([total.item()])}
    for k, (n, kl) in enumerate(terms):
        out[f"nll/{k}"] = np.array([n.item()])
        out[f"kl/{k}"] = np.array([kl.item()])
    out.update(pm.grads())
    write_exchange(argv[2], {"config": c}, out)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
