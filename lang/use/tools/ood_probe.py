#!/usr/bin/env python3
"""Does the frozen sentence encoder carry the task of an OOD-syn instruction?

For each test and (a sample of) OOD-syn instruction, the task of its nearest training phrasing
by cosine in the encoder's space (vectors from `mcil embed --full`). A TransferLangLfP policy can
only follow a synonym instruction that its goal encoder maps near the trained ones; this is a
ceiling on that, independent of any policy (docs/learning.md finding 16).

  python3 lang/use/tools/ood_probe.py [--mcil build/mcil] [--sample 2000] [--seed 1]
needs numpy and the encoder (deploy/fetch-encoder.sh)."""
import argparse
import random
import subprocess
import tempfile

import numpy as np


def phrases(mcil, which):
    out = subprocess.run([mcil, "phrases", "--list", which], capture_output=True, text=True, check=True).stdout
    return [line.split("\t", 1) for line in out.splitlines() if "\t" in line]


def embed(mcil, texts, cache):
    out = subprocess.run([mcil, "embed", "--full", "--cache", cache] + texts, capture_output=True, text=True,
                         check=True).stdout
    vecs = [[float(v) for v in line.split(" values ", 1)[1].split()] for line in out.splitlines()
            if line.startswith('"') and " values " in line]
    if len(vecs) != len(texts):
        raise SystemExit(f"mcil embed gave {len(vecs)} vectors for {len(texts)} texts")
    return np.array(vecs)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--mcil", default="build/mcil")
    ap.add_argument("--sample", type=int, default=2000, help="OOD-syn instructions to probe (0: all)")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    train, test, ood = (phrases(a.mcil, w) for w in ("train", "test", "ood_syn"))
    if a.sample:
        random.seed(a.seed)
        ood = random.sample(ood, min(a.sample, len(ood)))
    with tempfile.TemporaryDirectory() as tmp:
        cache = tmp + "/cache"
        t = embed(a.mcil, [x for _, x in train], cache)
        for name, rows in (("test", test), ("ood_syn", ood)):
            sim = embed(a.mcil, [x for _, x in rows], cache) @ t.T
            same = np.mean([train[j][0] == rows[i][0] for i, j in enumerate(sim.argmax(1))])
            print(f"{name}: {len(rows)} instructions; nearest training phrasing of the same task "
                  f"{100 * same:.1f}%; mean best cosine {sim.max(1).mean():.3f}")


if __name__ == "__main__":
    main()
