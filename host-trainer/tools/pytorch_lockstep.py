#!/usr/bin/env python3
"""Train the siMLPe recipe in PyTorch and in `intentmotion train` from the same initial weights on
the same batches, to check that the trainer optimises exactly as PyTorch does.

The siMLPe recipe: no intention embedding, loss L_re + L_v (mean per-joint L2 of positions and of
frame-to-frame velocities over the 10 predicted frames), Adam (L2 weight decay 1e-4, PyTorch's
`Adam(weight_decay)`), cosine learning rate 1e-2 -> 1e-5 over the run, batch 256, reversal flags
taken from the batch order file. The temporal layers have no bias here: LayerNorm over the features
cancels a bias that is constant over the features, so the trainer and core omit it too.
The trainer must run with its defaults for everything this script fixes: `--recipe simlpe`, no
`--warmup`, the default `--lr`, `--lr-min`, `--weight-decay`, `--batch` and `--stride 1`.

Needs numpy and torch (CPU). It is not part of the test suite: run it by hand, e.g. on the giver
track of ../shared/datasets/dhd-handover (see the README, "Same batches as PyTorch"):

    D=../shared/datasets/dhd-handover
    intentmotion init --model predictor-no-intention --seed 888 -o init.imw
    python3 host-trainer/tools/pytorch_lockstep.py order --data $D/giver --folds $D/folds.csv --test-fold 9 -o order.bin
    intentmotion train --data $D/giver --folds $D/folds.csv --test-fold 9 --recipe simlpe --init init.imw \\
        --batch-order order.bin -o ours.imw --history ours.json
    python3 host-trainer/tools/pytorch_lockstep.py train --data $D/giver --folds $D/folds.csv --test-fold 9 \\
        --init init.imw --batch-order order.bin -o torch.imw --losses torch.json
    python3 host-trainer/tools/pytorch_lockstep.py compare ours.json torch.json
    intentmotion eval --data $D/giver --folds $D/folds.csv --test-fold 9 --predictor torch.imw --json torch.eval.json

Batch order file (the trainer's `BatchPlan`): per iteration, BATCH window indices (u32 LE, into
the training windows: trials sorted by file name, then window start), then BATCH reversal bytes.
"""
import argparse
import csv
import json
import math
import struct
import sys
import time
import zlib
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

FRAMES_IN, FRAMES_OUT, FEATURES, BLOCKS = 50, 10, 27, 48
SPAN = FRAMES_IN + FRAMES_OUT
LN_EPS = 1e-5
HEADER = struct.Struct("<4sHBB8HII")  # magic, version, kind, storage, dims, payload length, CRC-32
KIND_SIMLPE, STORAGE_F32 = 1, 0
DIMS = (FRAMES_IN, FRAMES_OUT, FEATURES, BLOCKS, 2, 128, 64, 25)


def training_windows(data, folds_file, test_fold):
    """All 60-frame windows of the trials not in `test_fold`: (frames [N_frames, 27], starts [N])."""
    with open(folds_file) as f:
        folds = {row["file"]: int(row["fold"]) for row in csv.DictReader(f)}
    frames, starts, offset = [], [], 0
    for path in sorted(Path(data).glob("*.csv")):
        if path.name == "folds.csv" or folds[path.name] == test_fold:
            continue
        with open(path) as f:
            rows = csv.reader(f)
            header = next(rows)
            if header[1] != "nose_x" or header[27] != "right_hip_z":
                sys.exit(f"{path}: not the generic CSV layout")
            trial = np.asarray([[float(v) for v in row[1:28]] for row in rows], dtype=np.float32)
        frames.append(trial)
        starts.append(offset + np.arange(max(len(trial) - SPAN + 1, 0)))
        offset += len(trial)
    return torch.from_numpy(np.concatenate(frames)), torch.from_numpy(np.concatenate(starts))


def read_weights(path):
    """A siMLPe (kind 1) f32 weight file -> tensors in the file's (input-major) layout."""
    raw = Path(path).read_bytes()
    if len(raw) < HEADER.size:
        sys.exit(f"{path}: too short for a weight file")
    magic, version, kind, storage, *fields = HEADER.unpack_from(raw)
    dims, length, crc = tuple(fields[:8]), fields[8], fields[9]
    payload = raw[HEADER.size:]
    if (magic, version, kind, storage, dims) != (b"IMWF", 1, KIND_SIMLPE, STORAGE_F32, DIMS):
        sys.exit(f"{path}: not a version-1 f32 siMLPe weight file (intentmotion init --model predictor-no-intention)")
    if length != len(payload) or crc != zlib.crc32(payload):
        sys.exit(f"{path}: payload length or CRC-32 does not match the header")
    values = np.frombuffer(payload, "<f4")
    shapes = [(FEATURES, FEATURES), (FEATURES,)]
    shapes += [(FRAMES_IN, FRAMES_IN), (FEATURES,), (FEATURES,)] * BLOCKS
    shapes += [(FEATURES, FEATURES), (FEATURES,)]
    tensors, at = [], 0
    for shape in shapes:
        n = math.prod(shape)
        tensors.append(torch.tensor(values[at:at + n].reshape(shape)))
        at += n
    assert at == len(values), f"{path}: {len(values)} values, expected {at}"
    return tensors


def write_weights(path, tensors):
    payload = b"".join(t.detach().numpy().astype("<f4").tobytes() for t in tensors)
    header = HEADER.pack(b"IMWF", 1, KIND_SIMLPE, STORAGE_F32, *DIMS, len(payload), zlib.crc32(payload))
    Path(path).write_bytes(header + payload)


def dct_matrix(n):
    """Orthonormal DCT-II, row k = coefficient k: [n, n]."""
    k, t = np.arange(n)[:, None], np.arange(n)[None, :]
    scale = np.where(k == 0, math.sqrt(1.0 / n), math.sqrt(2.0 / n))
    return torch.tensor(scale * np.cos(math.pi * (t + 0.5) * k / n), dtype=torch.float32)


def forward(params, x, dct, idct):
    """x [B, 50, 27] -> 10 predicted frames [B, 10, 27]; `params` in the file's layout."""
    fc_in_w, fc_in_b, *blocks, fc_out_w, fc_out_b = params
    h = dct @ x @ fc_in_w + fc_in_b                    # [B, 50 coefficients, 27]
    for temporal, alpha, beta in zip(blocks[0::3], blocks[1::3], blocks[2::3]):
        u = temporal.t() @ h                           # [B, 50, 27]: mixes the 50 coefficients
        h = h + F.layer_norm(u, (FEATURES,), alpha, beta, LN_EPS)
    h = h @ fc_out_w + fc_out_b                        # [B, 50, 27]
    return (idct @ h)[:, :FRAMES_OUT] + x[:, -1:]      # [B, 10, 27]


def joint_l2(a, b):
    """[..., 27] -> per-joint distances [..., 9]."""
    return (a - b).reshape(*a.shape[:-1], 9, 3).norm(dim=-1)


def simlpe_loss(pred, truth):
    velocity = lambda x: x[:, 1:] - x[:, :-1]
    return joint_l2(pred, truth).mean() + joint_l2(velocity(pred), velocity(truth)).mean()


def cosine_lr(iteration, iters, lr_max=1e-2, lr_min=1e-5):
    """The trainer's schedule: lr_max at iteration 0, lr_min at iteration iters - 1."""
    progress = iteration / (iters - 1) if iters > 1 else 1.0
    return lr_min + 0.5 * (lr_max - lr_min) * (1.0 + math.cos(math.pi * progress))


def order_command(args):
    _, starts = training_windows(args.data, args.folds, args.test_fold)
    rng, n = np.random.default_rng(args.seed), len(starts)
    perm, at = rng.permutation(n), 0
    with open(args.output, "wb") as f:
        for _ in range(args.iters):
            if at + args.batch > n:
                perm, at = rng.permutation(n), 0
            f.write(perm[at:at + args.batch].astype("<u4").tobytes())
            f.write((rng.random(args.batch) < 0.5).astype("u1").tobytes())
            at += args.batch
    print(f"{args.output}: {args.iters} iterations of {args.batch} of the {n} training windows")


def train_command(args):
    torch.set_num_threads(args.threads)
    frames, starts = training_windows(args.data, args.folds, args.test_fold)
    params = [p.requires_grad_() for p in read_weights(args.init)]
    order = np.fromfile(args.batch_order, "u1")
    if len(order) % (5 * args.batch) != 0:
        sys.exit(f"{args.batch_order}: {len(order)} bytes is not a whole number of {args.batch}-window iterations")
    order = order.reshape(-1, 5 * args.batch)
    if len(order) < args.iters:
        sys.exit(f"{args.batch_order}: {len(order)} iterations, the run needs {args.iters}")
    if order[:, 4 * args.batch:].max() > 1 or order[:, :4 * args.batch].copy().view("<u4").max() >= len(starts):
        sys.exit(f"{args.batch_order}: a reversal flag other than 0/1, or a window index beyond {len(starts)}")
    dct = dct_matrix(FRAMES_IN)
    idct = dct.t().contiguous()
    opt = torch.optim.Adam(params, lr=1e-2, weight_decay=1e-4)
    span, losses, start = torch.arange(SPAN), [], time.time()
    for iteration in range(args.iters):
        record = order[iteration]
        indices = torch.from_numpy(record[:4 * args.batch].view("<u4").astype(np.int64))
        reverse = torch.from_numpy(record[4 * args.batch:].astype(bool))
        window = frames[starts[indices, None] + span]                     # [B, 60, 27]
        window = torch.where(reverse[:, None, None], window.flip(1), window)
        for group in opt.param_groups:
            group["lr"] = cosine_lr(iteration, args.iters)
        loss = simlpe_loss(forward(params, window[:, :FRAMES_IN], dct, idct), window[:, FRAMES_IN:])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses.append(loss.item())
        if iteration % 500 == 0 or iteration + 1 == args.iters:
            print(f"iteration {iteration}: loss {losses[-1]:.5f} ({time.time() - start:.0f} s)", flush=True)
    write_weights(args.output, params)
    Path(args.losses).write_text(json.dumps({"total": losses, "seconds": time.time() - start}))
    print(f"wrote {args.output} and {args.losses}")


def compare_command(args):
    ours = np.asarray(json.loads(Path(args.ours).read_text())["total"])
    theirs = np.asarray(json.loads(Path(args.theirs).read_text())["total"])
    n = min(len(ours), len(theirs))
    ours, theirs = ours[:n], theirs[:n]
    same = np.abs(ours - theirs) <= 1e-5 * np.abs(theirs)
    first_apart = int(np.argmin(same)) if not same.all() else n
    print(f"{n} iterations; the first whose losses differ by more than 1e-5 (relative): {first_apart}")
    for lo in range(0, n, max(n // 10, 1)):
        hi = min(lo + max(n // 10, 1), n)
        print(f"iterations {lo:5d}-{hi - 1:5d}: mean loss ours {ours[lo:hi].mean():.5f}, "
              f"PyTorch {theirs[lo:hi].mean():.5f}")
    tail = slice(max(n - 500, 0), n)
    rel = np.abs(ours[tail] - theirs[tail]) / theirs[tail]
    print(f"last {tail.stop - tail.start} iterations: mean |ours - PyTorch| / PyTorch {rel.mean():.4f}, "
          f"correlation {np.corrcoef(ours[tail], theirs[tail])[0, 1]:.4f}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name in ("order", "train"):
        p = sub.add_parser(name)
        p.add_argument("--data", required=True, help="folder of trial CSVs (generic layout)")
        p.add_argument("--folds", required=True, help="folds.csv")
        p.add_argument("--test-fold", type=int, required=True, help="the fold left out of training")
        p.add_argument("--iters", type=int, default=5000)
        p.add_argument("--batch", type=int, default=256)
        p.add_argument("-o", "--output", required=True)
    order = sub.choices["order"]
    order.add_argument("--seed", type=int, default=888)
    train = sub.choices["train"]
    train.add_argument("--init", required=True, help="initial siMLPe weight file (intentmotion init)")
    train.add_argument("--batch-order", required=True, help="file written by the order command")
    train.add_argument("--losses", required=True, help="per-iteration losses (JSON, key total)")
    train.add_argument("--threads", type=int, default=2)
    compare = sub.add_parser("compare")
    compare.add_argument("ours", help="intentmotion train --history JSON")
    compare.add_argument("theirs", help="the train command's --losses JSON")
    args = parser.parse_args()
    {"order": order_command, "train": train_command, "compare": compare_command}[args.command](args)


if __name__ == "__main__":
    main()
