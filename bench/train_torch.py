#!/usr/bin/env python3
"""The training step of `coldforge bench train`, in PyTorch (on the CPU, or with --device cuda on a GPU), for
the ratio in docs/performance.md.

Same networks (the paper's Simple 1/2, torchvision's AlexNet and VGG16 features, written out here so that
torchvision is not needed), adaptive average pool to 4x16, head 500-500-5 with ReLU between, contrastive
loss (margin 2), SGD lr 0.001 momentum 0.9, a batch of 16 pairs = 32 images through one forward pass, random
inputs. Each configuration runs in a process of its own so its peak RSS is its own.
On a GPU the step ends with torch.cuda.synchronize() before the clock stops, and the peak GPU memory
(torch.cuda.max_memory_allocated) is reported beside the host's peak RSS, and whether cuDNN may use TF32
(PyTorch's default, kept).
Needs: pip install torch   (PyPI's wheel runs on the CPU, and on an NVIDIA GPU with its driver)
Usage: python3 bench/train_torch.py [--arch simple1,simple2,alexnet,vgg16] [--input 128x512,32x128]
       [--batch 16] [--steps 3] [--threads 2] [--device cpu|cuda] [--json]
"""
import argparse
import json
import resource
import statistics
import subprocess
import sys
import time


def features(arch, nn):
    def seq(cfg, bn=False):
        layers, c = [], 3
        for v in cfg:
            if v == "M":
                layers.append(nn.MaxPool2d(2, 2))
            else:
                layers += [nn.Conv2d(c, v, 3, padding=1)] + ([nn.BatchNorm2d(v)] if bn else []) + [nn.ReLU(inplace=True)]
                c = v
        return nn.Sequential(*layers), c

    if arch in ("simple1", "simple2"):
        chans = [3, 8, 16] if arch == "simple1" else [3, 16, 32]
        layers, c = [], 3
        for o in chans:
            layers += [nn.Conv2d(c, o, 3, padding=1), nn.ReLU(inplace=True)]
            c = o
        layers.append(nn.MaxPool2d(2, 2))
        return nn.Sequential(*layers), c
    if arch == "alexnet":
        return nn.Sequential(
            nn.Conv2d(3, 64, 11, 4, 2), nn.ReLU(inplace=True), nn.MaxPool2d(3, 2),
            nn.Conv2d(64, 192, 5, padding=2), nn.ReLU(inplace=True), nn.MaxPool2d(3, 2),
            nn.Conv2d(192, 384, 3, padding=1), nn.ReLU(inplace=True),
            nn.Conv2d(384, 256, 3, padding=1), nn.ReLU(inplace=True),
            nn.Conv2d(256, 256, 3, padding=1), nn.ReLU(inplace=True), nn.MaxPool2d(3, 2)), 256
    if arch == "vgg16":
        return seq([64, 64, "M", 128, 128, "M", 256, 256, 256, "M", 512, 512, 512, "M", 512, 512, 512, "M"])
    raise SystemExit(f"unknown architecture {arch}")


def one(arch, h, w, batch, steps, threads, device):
    import torch
    import torch.nn as nn
    torch.set_num_threads(threads)
    torch.manual_seed(1)
    if device == "cuda" and not torch.cuda.is_available():
        raise RuntimeError("--device cuda: torch sees no CUDA GPU")
    feats, c = features(arch, nn)
    model = nn.Sequential(feats, nn.AdaptiveAvgPool2d((4, 16)), nn.Flatten(),
                          nn.Linear(c * 64, 500), nn.ReLU(), nn.Linear(500, 500), nn.ReLU(), nn.Linear(500, 5))
    model = model.to(device)
    opt = torch.optim.SGD(model.parameters(), lr=0.001, momentum=0.9)
    a = torch.rand(batch, 3, h, w, device=device)
    b = torch.rand(batch, 3, h, w, device=device)
    y = torch.tensor([i % 2 for i in range(batch)], dtype=torch.float32, device=device)
    sync = torch.cuda.synchronize if device == "cuda" else (lambda: None)

    def step():
        both = model(torch.cat([a, b]))
        da, db = both[:batch], both[batch:]
        d = torch.sqrt(((da - db) ** 2).sum(1) + 1e-12)
        loss = (0.5 * (1 - y) * d ** 2 + 0.5 * y * torch.clamp(2.0 - d, min=0) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        sync()

    step()
    times = []
    for _ in range(steps):
        t = time.perf_counter()
        step()
        times.append(time.perf_counter() - t)
    med = statistics.median(times)
    r = {"arch": arch, "input": [h, w], "batch": batch, "steps": steps, "step_s": med, "min_step_s": min(times),
         "pairs_per_s": batch / med, "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
         "torch": torch.__version__, "threads": threads, "device": device}
    if device == "cuda":
        r["gpu"] = torch.cuda.get_device_name()
        r["peak_gpu_mib"] = torch.cuda.max_memory_allocated() / 2**20
        # PyTorch's defaults, kept: cuDNN's convolutions may use TF32 (10-bit mantissa) on Ampere and later.
        r["cudnn_tf32"] = torch.backends.cudnn.allow_tf32
    return r


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--arch", default="simple1,simple2,alexnet,vgg16")
    p.add_argument("--input", default="128x512,32x128")
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--steps", type=int, default=3)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--device", choices=["cpu", "cuda"], default="cpu")
    p.add_argument("--json", action="store_true")
    p.add_argument("--one", help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.one:
        arch, size = a.one.split("@")
        h, w = (int(v) for v in size.split("x"))
        try:
            print(json.dumps(one(arch, h, w, a.batch, a.steps, a.threads, a.device)))
        except RuntimeError as e:
            print(json.dumps({"arch": arch, "input": [h, w], "error": str(e).splitlines()[0]}))
        return
    items = []
    for size in a.input.split(","):
        for arch in a.arch.split(","):
            out = subprocess.run([sys.executable, __file__, "--one", f"{arch}@{size}", "--batch", str(a.batch),
                                  "--steps", str(a.steps), "--threads", str(a.threads), "--device", a.device],
                             capture_output=True, text=True)
            r = json.loads(out.stdout) if out.stdout.strip() else {"arch": arch, "input": size, "error": out.stderr[-300:]}
            items.append(r)
            if not a.json:
                if "error" in r:
                    print(f"  {arch:<10} {size:<8} skipped: {r['error']}")
                else:
                    print(f"  {arch:<10} {size:<8} step {r['step_s']:8.3f} s   {r['pairs_per_s']:8.2f} pairs/s   peak RSS {r['peak_rss_mib']:7.0f} MiB")
    if a.json:
        json.dump({"bench": "train (PyTorch)", "items": items}, sys.stdout, indent=2)


if __name__ == "__main__":
    main()
