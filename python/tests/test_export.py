"""coldforge export + load_torch: the PyTorch branch gives the burn branch's descriptors (to 1e-4) on the
same images, and one SGD step from the same weights on the same batch gives the same loss and weights."""

import csv
import json

import numpy as np
import pytest

import coldforge
from conftest import cf

torch = pytest.importorskip("torch")


def descriptor_cache(run, n):
    """The descriptors `coldforge localize` cached for a set of n images (RUNDIR/descriptors/*.f32)."""
    for path in sorted((run / "descriptors").glob("*.f32")):
        raw = path.read_bytes()
        head, body = raw.split(b"\n", 1)
        _, count, dim = head.decode().split()
        if int(count) == n:
            return np.frombuffer(body, "<f4").reshape(int(count), int(dim))
    raise AssertionError(f"no cache of {n} descriptors in {run / 'descriptors'}")


@pytest.mark.parametrize("arch,size,extra", [
    ("simple2", "16x64", []),
    ("simple1", "16x64", ["--pool", "4x16"]),
    ("vgg11_bn", "32x128", ["--pool", "1x4"]),
    ("densenet", "32x128", []),
])
def test_the_torch_branch_gives_coldforge_descriptors(building, arch, size, extra):
    run = f"run-{arch}"
    cf("train", "--data", "p/panoramas.csv", "--arch", arch, "--input", size, "--task", "pose",
       "--epochs", "1", "--pairs-per-epoch", "16", "--lr", "0.001", "--seed", "4", *extra, "--out", run,
       cwd=building)
    out = cf("export", "--model", run, "--out", f"{run}.safetensors", cwd=building)
    assert "export:" in out
    spec = json.loads((building / f"{run}.json").read_text())
    assert spec["format"] == "coldforge-export/1" and spec["arch"] == arch
    cf("localize", "--model", run, "--map", "p/panoramas.csv", "--test", "p/panoramas.csv", "--out", f"loc-{arch}",
       cwd=building)
    with open(building / "p" / "panoramas.csv") as f:
        keys = [r["key"] for r in csv.DictReader(f)]
    want = descriptor_cache(building / run, len(keys))
    net = coldforge.load_torch(building / f"{run}.safetensors")
    h, w = spec["input"]
    images = coldforge.Images(building / "p" / "panoramas.csv")
    x = torch.from_numpy(np.stack([images.input(k, (h, w), spec["imagenet"]) for k in keys]))
    with torch.no_grad():
        got = net(x).numpy()
    assert got.shape == want.shape
    assert np.abs(got - want).max() < 1e-4, np.abs(got - want).max()
    # An input of another size than the branch was trained at is refused, saying which it takes.
    with pytest.raises(ValueError, match=rf"N x 3 x {h} x {w} \(net.spec\['input'\]"):
        net(torch.zeros(1, 3, 2 * h, 2 * w))


def test_one_sgd_step_gives_the_same_loss_and_weights(building):
    run, batch, lr = "run-step", 16, 0.01
    cf("train", "--data", "p/panoramas.csv", "--arch", "simple2", "--input", "16x64", "--task", "pose",
       "--same", "0.4", "--epochs", "1", "--pairs-per-epoch", str(batch), "--batch", str(batch), "--lr", str(lr),
       "--seed", "8", "--out", run, cwd=building)
    cf("export", "--model", run, "--epoch", "0", "--out", "step0.safetensors", cwd=building)
    cf("export", "--model", run, "--out", "step1.safetensors", cwd=building)
    config = json.loads((building / run / "config.json").read_text())
    with open(building / run / "metrics.csv") as f:
        burn_loss = float(next(csv.DictReader(f))["loss"])
    net = coldforge.load_torch(building / "step0.safetensors").train()
    after = coldforge.load_torch(building / "step1.safetensors")
    # The trainer's first batch: epoch 0 of its sampler (seed, task, same, K_b as config.json records).
    sampler = coldforge.PairSampler(building / "p" / "panoramas.csv", task="pose", same=0.4, seed=8,
                                    kb=config["k_b"], count=batch)
    images = coldforge.Images(building / "p" / "panoramas.csv")
    pairs = list(sampler.epoch(0))
    a = torch.from_numpy(np.stack([images.input(p[0], (16, 64)) for p in pairs]))
    b = torch.from_numpy(np.stack([images.input(p[1], (16, 64)) for p in pairs]))
    y = torch.tensor([p[2] for p in pairs], dtype=torch.float32)
    opt = torch.optim.SGD(net.parameters(), lr=lr, momentum=config["momentum"])
    both = net(torch.cat([a, b]))
    d = torch.sqrt(((both[:batch] - both[batch:]) ** 2).sum(1) + 1e-12)
    m = config["margin"]
    loss = (0.5 * ((1 - y) * d**2 + y * torch.clamp(m - d, min=0) ** 2)).mean()
    assert abs(loss.item() - burn_loss) < 1e-4 * max(1.0, abs(burn_loss)), (loss.item(), burn_loss)
    opt.zero_grad()
    loss.backward()
    opt.step()
    for (name, p), (_, q) in zip(net.state_dict().items(), after.state_dict().items()):
        assert torch.allclose(p, q, atol=1e-4), (name, (p - q).abs().max().item())


def test_bad_exports_raise(building, tmp_path):
    with pytest.raises(FileNotFoundError, match="coldforge export"):
        coldforge.load_torch(tmp_path / "none.safetensors")
    (tmp_path / "x.safetensors").write_bytes(b"\x02")
    (tmp_path / "x.json").write_text(json.dumps({"format": "coldforge-export/1"}))
    with pytest.raises(ValueError, match="not a safetensors file"):
        coldforge.load_torch(tmp_path / "x.safetensors")
    (tmp_path / "y.safetensors").write_bytes(b"")
    (tmp_path / "y.json").write_text(json.dumps({"format": "other/9"}))
    with pytest.raises(ValueError, match="coldforge-export/1"):
        coldforge.load_torch(tmp_path / "y.safetensors")
