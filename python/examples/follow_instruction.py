#!/usr/bin/env python3
"""Load a checkpoint, follow one typed instruction in the playroom for N steps, save frames as PNG.

    PYTHONPATH=build/python /usr/bin/python3 python/examples/follow_instruction.py \
        runs/default/ckpt/ckpt-000028000.ckpt "open the drawer" --steps 240 --every 10 --out frames/

Uses only numpy and the mcil module; the PNG files are written with zlib and struct.
"""
import argparse
import os
import struct
import sys
import zlib

import numpy as np

import mcil


def write_png(path, rgb):
    """rgb: uint8 [H, W, 3], row 0 at the top."""
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    h, w, _ = rgb.shape
    raw = b"".join(b"\x00" + rgb[y].tobytes() for y in range(h))  # filter type 0 on every row

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n")
        f.write(chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)))  # 8-bit RGB
        f.write(chunk(b"IDAT", zlib.compress(raw, 6)))
        f.write(chunk(b"IEND", b""))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint", help="model checkpoint (`mcil eval --untrained PATH` writes one)")
    ap.add_argument("instruction", help='what to do, e.g. "open the drawer"')
    ap.add_argument("--steps", type=int, default=240, help="control steps (30 Hz: 240 = 8 s)")
    ap.add_argument("--every", type=int, default=10, help="save a frame every this many steps")
    ap.add_argument("--size", type=int, default=200, help="frame side in pixels (at most 256)")
    ap.add_argument("--seed", type=int, default=1, help="scene and policy seed")
    ap.add_argument("--out", default="frames", help="directory for frame_NNNNNN.png")
    args = ap.parse_args(argv)
    if args.steps < 1 or args.every < 1:
        ap.error("--steps and --every must be >= 1")

    policy = mcil.Policy.load(args.checkpoint, seed=args.seed)
    # the playroom as the model was trained in it (control rate, image settings): its stored config,
    # kept beside the frames.
    os.makedirs(args.out, exist_ok=True)
    config = os.path.join(args.out, "config.pbtxt")
    with open(config, "w") as f:
        f.write(policy.config)
    env = mcil.Env(config=config, seed=args.seed)
    print(f"{policy.path}: step {policy.step}, method {policy.method}; '{args.instruction}' for {args.steps} steps")

    obs, info = env.reset()
    saved = 0

    def save(t):
        nonlocal saved
        write_png(os.path.join(args.out, f"frame_{t:06d}.png"), env.render(args.size))
        saved += 1

    save(0)
    for t in range(1, args.steps + 1):
        extra = {"image": env.render(policy.image_size)} if policy.pixels else {}
        action = policy.act(obs, instruction=args.instruction, **extra)
        obs, reward, terminated, truncated, info = env.step(action)
        for task in info["events"]:
            print(f"  step {t}: {task}")
        if t % args.every == 0:
            save(t)
        if terminated:
            print(f"  step {t}: the scene was lost (the block left the desk); stopping")
            break
    print(f"{saved} frame(s) in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
