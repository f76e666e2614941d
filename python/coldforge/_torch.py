"""A coldforge branch rebuilt in PyTorch from `coldforge export`'s files (load_torch, docs/python.md).

The modules are named as the branch's own (`backbone.seq.features.K`, `backbone.dense.*`, `head.L`), so
the exported tensors load by name; each computes what its burn counterpart computes (the same ops,
paddings and strides; batch norm with eps 1e-5 on its running statistics in eval mode)."""

import json
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

FORMAT = "coldforge-export/1"
_DTYPES = {"F32": np.float32, "F64": np.float64, "F16": np.float16, "I64": np.int64, "I32": np.int32}


def read_safetensors(path):
    """The tensors of a safetensors file as NumPy arrays, by name (standard library + NumPy only)."""
    raw = Path(path).read_bytes()
    if len(raw) < 8:
        raise ValueError(f"{path}: not a safetensors file (shorter than its header)")
    n = int.from_bytes(raw[:8], "little")
    try:
        header = json.loads(raw[8 : 8 + n])
    except ValueError as e:
        raise ValueError(f"{path}: not a safetensors file ({e})") from None
    body = memoryview(raw)[8 + n :]
    out = {}
    for name, t in header.items():
        if name == "__metadata__":
            continue
        if t["dtype"] not in _DTYPES:
            raise ValueError(f"{path}: tensor {name} has dtype {t['dtype']}, which this reader does not take")
        start, end = t["data_offsets"]
        out[name] = np.frombuffer(body[start:end], dtype=_DTYPES[t["dtype"]]).reshape(t["shape"]).copy()
    return out


class Sequential(nn.Module):
    def __init__(self, ops):
        super().__init__()
        self.ops = [dict(op) for op in ops]
        layers, channels = [], 3
        for op in self.ops:
            if op["op"] == "conv":
                layers.append(nn.Conv2d(channels, op["out"], op["k"], op["s"], op["p"]))
                channels = op["out"]
            elif op["op"] == "norm":
                layers.append(nn.BatchNorm2d(channels))
            elif op["op"] not in ("relu", "maxpool"):
                raise ValueError(f"unknown op {op['op']!r} in the architecture file")
        self.features = nn.ModuleList(layers)

    def forward(self, x):
        layers = iter(self.features)
        for op in self.ops:
            kind = op["op"]
            if kind in ("conv", "norm"):
                x = next(layers)(x)
            elif kind == "relu":
                x = F.relu(x)
            else:
                x = F.max_pool2d(x, op["k"], op["s"])
        return x


class DenseLayer(nn.Module):
    def __init__(self, channels, growth=32):
        super().__init__()
        self.norm1 = nn.BatchNorm2d(channels)
        self.conv1 = nn.Conv2d(channels, 4 * growth, 1, bias=False)
        self.norm2 = nn.BatchNorm2d(4 * growth)
        self.conv2 = nn.Conv2d(4 * growth, growth, 3, padding=1, bias=False)

    def forward(self, x):
        y = self.conv1(F.relu(self.norm1(x)))
        return torch.cat([x, self.conv2(F.relu(self.norm2(y)))], 1)


class Transition(nn.Module):
    def __init__(self, channels):
        super().__init__()
        self.norm = nn.BatchNorm2d(channels)
        self.conv = nn.Conv2d(channels, channels // 2, 1, bias=False)

    def forward(self, x):
        return F.avg_pool2d(self.conv(F.relu(self.norm(x))), 2)


class DenseNet121(nn.Module):
    def __init__(self, blocks=(6, 12, 24, 16), growth=32):
        super().__init__()
        self.conv0 = nn.Conv2d(3, 64, 7, 2, 3, bias=False)
        self.norm0 = nn.BatchNorm2d(64)
        channels, self.blocks, self.transitions = 64, nn.ModuleList(), nn.ModuleList()
        for b, n in enumerate(blocks):
            layers = nn.ModuleList()
            for _ in range(n):
                layers.append(DenseLayer(channels, growth))
                channels += growth
            self.blocks.append(layers)
            if b + 1 < len(blocks):
                self.transitions.append(Transition(channels))
                channels //= 2
        self.norm5 = nn.BatchNorm2d(channels)

    def forward(self, x):
        x = F.max_pool2d(F.relu(self.norm0(self.conv0(x))), 3, 2, 1)
        for b, layers in enumerate(self.blocks):
            for layer in layers:
                x = layer(x)
            if b < len(self.transitions):
                x = self.transitions[b](x)
        return F.relu(self.norm5(x))


class Backbone(nn.Module):
    def __init__(self, spec):
        super().__init__()
        if spec["arch"] == "densenet":
            self.dense = DenseNet121()
        else:
            self.seq = Sequential(spec["ops"])

    def forward(self, x):
        return self.dense(x) if hasattr(self, "dense") else self.seq(x)


class Branch(nn.Module):
    """One Siamese branch: extractor, optional adaptive average pool, flatten, head (ReLU between)."""

    def __init__(self, spec, flattened):
        super().__init__()
        self.spec = spec
        self.backbone = Backbone(spec)
        self.pool = tuple(spec["pool"]) if spec.get("pool") else None
        sizes, self.head = [flattened] + list(spec["head"]), nn.ModuleList()
        for i, o in zip(sizes, sizes[1:]):
            self.head.append(nn.Linear(i, o))

    def features(self, x):
        x = self.backbone(x)
        if self.pool is not None:
            x = F.adaptive_avg_pool2d(x, self.pool)
        return torch.flatten(x, 1)

    def forward(self, x):
        want = tuple(self.spec["input"])
        if x.dim() != 4 or x.shape[1] != 3 or tuple(x.shape[-2:]) != want:
            raise ValueError(
                f"input of shape {tuple(x.shape)}, but this branch takes N x 3 x {want[0]} x {want[1]} "
                f"(net.spec['input'], the size it was trained at): convert with "
                f"coldforge.Images(...).inputs(keys, size={want}) or PairDataset(..., size={want})"
            )
        x = self.features(x)
        for i, fc in enumerate(self.head):
            x = fc(x)
            if i + 1 < len(self.head):
                x = F.relu(x)
        return x


def load(path):
    path = Path(path)
    arch_file = path.with_suffix(".json")
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file (write it with `coldforge export --model RUNDIR --out {path}`)")
    if not arch_file.is_file():
        raise FileNotFoundError(f"{arch_file}: the architecture file `coldforge export` writes beside {path.name} is missing")
    spec = json.loads(arch_file.read_text())
    if spec.get("format") != FORMAT:
        raise ValueError(f"{arch_file}: format {spec.get('format')!r}, but this coldforge reads {FORMAT!r}")
    tensors = read_safetensors(path)
    first = tensors.get("head.0.weight")
    if first is None:
        raise ValueError(f"{path}: no tensor head.0.weight: not a coldforge export")
    net = Branch(spec, first.shape[1])
    state = {k: torch.from_numpy(v) for k, v in tensors.items()}
    missing, unexpected = net.load_state_dict(state, strict=False)
    missing = [m for m in missing if not m.endswith("num_batches_tracked")]
    if missing or unexpected:
        raise ValueError(f"{path}: the tensors do not fit the architecture of {arch_file.name}: "
                         f"missing {missing[:3]}, unexpected {unexpected[:3]}")
    return net.eval()
