#!/usr/bin/python3
# PyTorch reference for bench/nn/nn_bench.cc: the same linear and LSTM forward+backward at the
# same sizes, float32, on N threads (default 2). prints ms per iteration.
#   /usr/bin/python3 bench/nn/torch_layers.py [threads] [name-regex]
import re
import sys
import time

import torch

threads = int(sys.argv[1]) if len(sys.argv) > 1 else 2
pattern = re.compile(sys.argv[2] if len(sys.argv) > 2 else ".")
torch.set_num_threads(threads)
torch.manual_seed(0)


def report(name, fn):
    if pattern.search(name):
        print(f"torch {name}: {bench(fn)}  ({threads} threads)", flush=True)


def bench(fn, min_time=2.0):
    """returns 'wall ms (cpu ms)' per iteration; cpu time is less disturbed by a busy machine."""
    fn()  # warm-up
    n, t0, c0 = 0, time.perf_counter(), time.process_time()
    while True:
        fn()
        n += 1
        el = time.perf_counter() - t0
        if el > min_time and n >= 3:
            return f"{el / n * 1e3:.2f} ms wall ({(time.process_time() - c0) / n * 1e3:.2f} ms cpu)"


for H, B, T in [(256, 32, 32), (2048, 64, 32)]:
    R = B * T
    lin = torch.nn.Linear(H, H)
    x = torch.randn(R, H, requires_grad=True)
    g = torch.randn(R, H)

    def linear_step():
        lin.zero_grad()
        x.grad = None
        lin(x).backward(g)

    report(f"Linear/{H}/{B}/{T}", linear_step)

    lstm = torch.nn.LSTM(H, H, batch_first=True)
    xs = torch.randn(B, T, H, requires_grad=True)
    lens = torch.tensor([T - (i * (T // 2)) // B for i in range(B)])
    gout = torch.randn(B, T, H)

    def lstm_fwd():
        with torch.no_grad():
            lstm(xs)

    def lstm_fwd_bwd():
        lstm.zero_grad()
        xs.grad = None
        packed = torch.nn.utils.rnn.pack_padded_sequence(xs, lens, batch_first=True, enforce_sorted=True)
        out, _ = lstm(packed)
        out, _ = torch.nn.utils.rnn.pad_packed_sequence(out, batch_first=True, total_length=T)
        out.backward(gout)

    report(f"LstmForward/{H}/{B}/{T}", lstm_fwd)
    def lstm_fwd_bwd_full():
        lstm.zero_grad()
        xs.grad = None
        out, _ = lstm(xs)
        out.backward(gout)

    report(f"LstmForwardBackward/{H}/{B}/{T} (packed, lengths T/2..T)", lstm_fwd_bwd)
    report(f"LstmForwardBackwardFull/{H}/{B}/{T} (no packing, all lengths T)", lstm_fwd_bwd_full)

# action head: discretized logistic mixture, 1024 rows x 8 dims x 10 components, 256 bins
R, A, K, NB = 1024, 8, 10, 256
P = (0.5 * torch.randn(R, A, 3 * K)).requires_grad_()
target = torch.randint(0, NB, (R, A))


def mixture_step():
    P.grad = None
    logits, means, ls = P[..., :K], P[..., K:2 * K], P[..., 2 * K:].clamp(min=-7.0)
    x = (-1 + 2 * target.float() / (NB - 1)).unsqueeze(-1)
    inv = torch.exp(-ls)
    c = x - means
    p_in, m_in = inv * (c + 1 / (NB - 1)), inv * (c - 1 / (NB - 1))
    cdf_p, cdf_m = torch.sigmoid(p_in), torch.sigmoid(m_in)
    log_cdf_p = p_in - torch.nn.functional.softplus(p_in)
    log_1m_cdf_m = -torch.nn.functional.softplus(m_in)
    delta = cdf_p - cdf_m
    mid = inv * c
    log_pdf_mid = mid - ls - 2 * torch.nn.functional.softplus(mid) - torch.log(torch.tensor((NB - 1) / 2))
    inner = torch.where(delta > 1e-5, torch.log(delta.clamp(min=1e-12)), log_pdf_mid)
    t = target.unsqueeze(-1)
    lp = torch.where(t == 0, log_cdf_p, torch.where(t == NB - 1, log_1m_cdf_m, inner))
    lp = torch.logsumexp(lp + torch.log_softmax(logits, -1), -1)
    lp.sum().backward()


report(f"LogisticMixture/{R}", mixture_step)

# vision stack on 64x64 RGB, 256 frames, forward + backward (no input gradient)
N = 256
convs = torch.nn.Sequential(torch.nn.Conv2d(3, 32, 8, 4), torch.nn.ReLU(), torch.nn.Conv2d(32, 64, 4, 2),
                            torch.nn.ReLU(), torch.nn.Conv2d(64, 64, 3, 1))
img = torch.randn(N, 3, 64, 64)


def vision_step():
    convs.zero_grad()
    a = convs(img)  # [N, 64, 4, 4]
    n, c, h, w = a.shape
    p = torch.softmax(a.reshape(n, c, h * w), -1).reshape(n, c, h, w)
    xs = torch.linspace(-1, 1, w)
    ys = torch.linspace(-1, 1, h)
    feat = torch.stack([(p.sum(2) * xs).sum(-1), (p.sum(3) * ys).sum(-1)], -1)
    feat.sum().backward()


report(f"VisionConvs/{N}", vision_step)
