#!/usr/bin/python3
"""The fit recipe checked outside mcil: a PyTorch policy (LSTM or MLP over [state, goal state],
optionally a linear skip to the head) with the same discretized logistic mixture loss as
nn/layers.h (10 components, 256 bins), trained on ONE fixed batch of real play windows written by
`mcil overfit --dump FILE`. It shows that the slow fitting of docs/learning.md finding 12 is the
loss and the optimiser settings (gradient clip at norm 1, log-scale floor -7), not a bug of ours.

  mcil overfit --play data/one --dump /tmp/batch32.bin --windows 32
  /usr/bin/python3 bench/model/torch_fit.py /tmp/batch32.bin VARIANT STEPS LR [CLIP [LOG_SCALE_MIN]]
VARIANT: lstm, lstm_skip, mlp, mlp_skip. Prints the NLL per frame, the gradient norm before
clipping, and the mode action's mean bin error per dimension on the batch.
"""
import sys

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as Fn

torch.set_num_threads(2)
torch.manual_seed(0)
path, variant, steps, lr = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
CLIP = float(sys.argv[5]) if len(sys.argv) > 5 else 1.0
LSMIN = float(sys.argv[6]) if len(sys.argv) > 6 else -7.0
raw = open(path,'rb').read()
B,T = np.frombuffer(raw[:8], np.int32); o=8
st = np.frombuffer(raw[o:o+4*B*T*19], np.float32).reshape(B,T,19); o+=4*B*T*19
ac = np.frombuffer(raw[o:o+4*B*T*8], np.int32).reshape(B,T,8); o+=4*B*T*8
ln = np.frombuffer(raw[o:o+4*B], np.int32); o+=4*B
gs = np.frombuffer(raw[o:o+4*B*19], np.float32).reshape(B,19)
mask = torch.tensor(np.arange(T)[None,:] < ln[:,None]).float()
flat = st.reshape(-1,19)[mask.numpy().reshape(-1)>0]
mu, sd = flat.mean(0), np.maximum(flat.std(0),1e-3)
S = torch.tensor((st-mu)/sd).float(); G = torch.tensor((gs-mu)/sd).float()
A = torch.tensor(ac).long(); NB=256; M=10
x = torch.cat([S, G[:,None,:].expand(B,T,19)], -1)
def dlogistic_nll(p, tgt):  # p [...,8,3M]
    logit, m, ls = p[...,:M], p[...,M:2*M], p[...,2*M:].clamp(min=LSMIN)
    c = (2*tgt.float()/(NB-1) - 1)[...,None]; hw = 1/(NB-1); inv = torch.exp(-ls)
    pl, mn = inv*(c-m+hw), inv*(c-m-hw)
    cdf_p, cdf_m = torch.sigmoid(pl), torch.sigmoid(mn)
    mid = torch.log(torch.clamp(cdf_p-cdf_m, min=1e-12))
    lo = pl - Fn.softplus(pl); hi = -Fn.softplus(mn)
    t = tgt[...,None]
    lp = torch.where(t==0, lo, torch.where(t==NB-1, hi, mid))
    return -torch.logsumexp(lp + torch.log_softmax(logit,-1), -1)
def mode_bins(p):
    logit, m, ls = p[...,:M], p[...,M:2*M], p[...,2*M:].clamp(min=LSMIN)
    bins = torch.arange(NB).float(); c = (2*bins/(NB-1)-1)
    inv = torch.exp(-ls)[...,None]; hw=1/(NB-1)
    d = m[...,None]
    P = torch.sigmoid(inv*(c+hw-d)) - torch.sigmoid(inv*(c-hw-d))
    w = torch.softmax(logit,-1)[...,None]
    return (w*P).sum(-2).argmax(-1)
class Net(nn.Module):
    def __init__(s, v):
        super().__init__(); s.v=v; H=256
        if v.startswith('mlp'): s.body = nn.Sequential(nn.Linear(38,H), nn.ReLU(), nn.Linear(H,H), nn.ReLU())
        else: s.body = nn.LSTM(38, H, batch_first=True)
        s.out = nn.Linear(H, 8*3*M)
        if 'skip' in v: s.skip = nn.Linear(38, 8*3*M)
    def forward(s, x):
        h = s.body(x) if s.v.startswith('mlp') else s.body(x)[0]
        y = s.out(h)
        if 'skip' in s.v: y = y + s.skip(x)
        return y.view(*x.shape[:2], 8, 3*M)
net = Net(variant); opt = torch.optim.Adam(net.parameters(), lr=lr)
for i in range(1, steps+1):
    nll = (dlogistic_nll(net(x), A).sum(-1)*mask).sum()/mask.sum()
    opt.zero_grad(); nll.backward(); gn = torch.nn.utils.clip_grad_norm_(net.parameters(), CLIP); opt.step()
    if i % (steps//6) == 0 or i == 1:
        with torch.no_grad():
            e = ((mode_bins(net(x)) - A).abs().float()*mask[...,None]).sum((0,1))/mask.sum()
        print(f"{variant} {i:5d} nll {nll.item():7.3f} gn {gn:8.1f} bin err x {e[0]:.2f} y {e[1]:.2f} z {e[2]:.2f} yaw {e[5]:.2f} f1 {e[6]:.2f}")
