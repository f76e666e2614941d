#!/usr/bin/env python3
"""The paper's Simple 2 Siamese network trained in PyTorch from a coldforge shard folder, fed by
coldforge.PairLoader (batches made by the library's own threads, docs/python.md).

Simple 2 as coldforge builds it (docs/train.md): three 3x3 convolutions with 3, 16 and 32 filters, each
followed by ReLU, one 2x2 max pool, the last feature map flattened (no pooling: the paper's reading), then
a head of fully connected layers 500-500-5 with ReLU between.
Both images of a pair go through the same branch; the contrastive loss with margin 1 is
0.5 * ((1 - y) d^2 + y max(0, 1 - d)^2), d the Euclidean distance of the two descriptors; SGD with
momentum 0.9. Labels come from coldforge's pair sampler (room task: 0 same room, 1 different; pose task:
distance / K_b within a room, 1 across).

Usage:
  python examples/train_torch.py SHARDS [--task pose] [--size 32x128] [--epochs 2] [--pairs 256]
                                 [--batch 16] [--lr 0.01] [--workers 2] [--seed 1] [--out model.pt]
Needs: pip install ./python torch
"""
import argparse
import time

import torch
import torch.nn as nn

import coldforge


def simple2(h, w, head=(500, 500, 5)):
    layers, c = [], 3
    for out in (3, 16, 32):
        layers += [nn.Conv2d(c, out, 3, padding=1), nn.ReLU()]
        c = out
    layers += [nn.MaxPool2d(2, 2), nn.Flatten()]
    width = c * (h // 2) * (w // 2)
    for i, n in enumerate(head):
        layers.append(nn.Linear(width, n))
        if i < len(head) - 1:
            layers.append(nn.ReLU())
        width = n
    return nn.Sequential(*layers)


def contrastive(da, db, y, margin=1.0):
    d = torch.sqrt(((da - db) ** 2).sum(1) + 1e-12)
    return (0.5 * ((1 - y) * d**2 + y * torch.clamp(margin - d, min=0) ** 2)).mean()


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("shards", help="a shard folder written by `coldforge materialize` (or a panorama manifest)")
    p.add_argument("--task", default="pose", choices=["room", "pose"])
    p.add_argument("--same", type=float, default=0.4, help="share of same-room pairs (the paper's best: 0.4)")
    p.add_argument("--size", default="32x128", help="network input HxW")
    p.add_argument("--epochs", type=int, default=2)
    p.add_argument("--pairs", type=int, default=None, help="pairs per epoch (default: the images)")
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--lr", type=float, default=0.01)
    p.add_argument("--workers", type=int, default=2, help="the loader's threads")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--out", default=None, help="save the trained branch's state_dict here")
    a = p.parse_args()
    h, w = (int(v) for v in a.size.lower().split("x"))
    torch.manual_seed(a.seed)
    torch.set_num_threads(a.threads)

    loader = coldforge.PairLoader(a.shards, task=a.task, same=a.same, seed=a.seed, count=a.pairs,
                                  size=(h, w), batch_size=a.batch, threads=a.workers)
    model = simple2(h, w)
    opt = torch.optim.SGD(model.parameters(), lr=a.lr, momentum=0.9)
    print(f"train_torch: Simple 2 at {h}x{w}, {a.task} task, {len(loader)} batches of {a.batch} a epoch x "
          f"{a.epochs} epochs, {a.workers} loader threads, from {a.shards}")
    for epoch in range(a.epochs):
        loader.set_epoch(epoch)
        started, total, n = time.perf_counter(), 0.0, 0
        for xa, xb, y in loader:
            both = model(torch.cat([xa, xb]))
            loss = contrastive(both[: len(y)], both[len(y):], y)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(y)
            n += len(y)
        seconds = time.perf_counter() - started
        print(f"epoch {epoch + 1}: loss {total / n:.4f} ({n} pairs, {seconds:.1f} s, {n / seconds:.0f} pairs/s)")
    if a.out:
        torch.save(model.state_dict(), a.out)
        print(f"saved {a.out}")


if __name__ == "__main__":
    main()
