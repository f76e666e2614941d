"""coldforge from Python: shard folders by key, labelled pairs, bit-exact effects and a PyTorch-ready
pair dataset, all computed by the coldforge library itself (the same bytes and pairs as the command line).

    import coldforge
    shards = coldforge.Shards("shards")               # a folder written by `coldforge materialize`
    image, meta = shards["seq2_cloudy3-00012-v117"]   # H x W x 3 uint8, dict
    sampler = coldforge.PairSampler("sets/training1.csv", task="pose", seed=1)
    for a_key, b_key, label in sampler.epoch(0): ...
    out = coldforge.Recipe("brightness(-50); rotate(115)")(image)
    ds = coldforge.PairDataset("shards", task="pose", size=(128, 512))   # torch DataLoader-ready

docs/python.md describes the API; every error is a Python exception carrying the library's message.
"""

from __future__ import annotations

import json as _json
import multiprocessing as _mp
import os as _os
from multiprocessing import context as _mp_context
from typing import Any, Callable, Iterator, List, Optional, Sequence, Tuple

import numpy as _np

from . import _native

__all__ = [
    "Shards",
    "PairSampler",
    "PairDataset",
    "PairLoader",
    "Recipe",
    "Plan",
    "Images",
    "load_torch",
    "DamagedDataError",
    "UnsupportedError",
    "__version__",
]

__version__: str = _native.__version__
Recipe = _native.Recipe
Plan = _native.Plan
Images = _native.Images
DamagedDataError = _native.DamagedDataError
UnsupportedError = _native.UnsupportedError


def load_torch(path: "str | _os.PathLike[str]"):
    """The branch `coldforge export --model RUNDIR --out PATH` wrote, as a `torch.nn.Module` in eval mode
    (PATH the .safetensors file; its architecture file PATH.json beside it): `net(x)` on a float32 batch
    N x 3 x H x W (the trainer's inputs: `Images.input` or `PairDataset` at the export's `input` size)
    gives the descriptors coldforge gives. `net.spec` is the architecture file."""
    from . import _torch

    return _torch.load(path)


class _Reopened:
    """A native object made from its constructor's arguments, which it pickles as: unpickled (in a
    DataLoader worker process, say) it makes its own on first use."""

    _native_type: Any

    def __init__(self, **args: Any) -> None:
        self._args = args
        self._native = self._native_type(**args)

    def _open(self) -> Any:
        if self._native is None:
            self._native = self._native_type(**self._args)
        return self._native

    def __getstate__(self) -> dict:
        return {"args": self._args}

    def __setstate__(self, state: dict) -> None:
        self._args = state["args"]
        self._native = None


class Shards(_Reopened):
    """A shard folder (`coldforge materialize`), read by key through its key table (`index.keys`):
    a few positioned reads and one seek per sample, however large the folder.

    `len(shards)`, `shards.keys()`, `key in shards`, `shards[key] -> (image, meta)` (H x W x 3 uint8
    array, the sample's metadata as a dict), `shards.raw(key)` (the stored image bytes, as
    `coldforge get` writes them) and `shards.verify()` (problems as dicts, empty when sound).
    Pickles as its path and reopens lazily, so DataLoader worker processes each open their own.
    """

    _native_type = _native.Shards

    def __init__(self, path: "str | _os.PathLike[str]") -> None:
        super().__init__(path=_os.fspath(path))

    @property
    def path(self) -> str:
        """The shard folder."""
        return self._args["path"]

    @property
    def config(self) -> dict:
        """The folder's dataset (`materialize.json`): plan, seed, codec, container, classes, sources."""
        return _json.loads(self._open().config_json())

    def __len__(self) -> int:
        return len(self._open())

    def __contains__(self, key: object) -> bool:
        return isinstance(key, str) and key in self._open()

    def __iter__(self) -> Iterator[str]:
        return iter(self.keys())

    def keys(self) -> list:
        """Every sample key, sorted (the dataset's sources x variants, from `materialize.json`)."""
        return self._open().keys()

    def __getitem__(self, key: str) -> Tuple[Any, dict]:
        image, meta = self._open().get(key)
        return image, _json.loads(meta)

    def raw(self, key: str) -> bytes:
        """The stored image bytes of `key` (JPEG, PNG or .npy), exactly as `coldforge get` writes them."""
        return self._open().raw(key)

    def verify(self) -> list:
        """Checks every shard and sample as `coldforge verify` does: the problems as dicts (shard, key or
        None, problem), empty when the folder is sound. Ctrl-C interrupts it."""
        return [
            {"shard": shard, "key": key, "problem": problem}
            for shard, key, problem in self._open().verify()
        ]

    def __repr__(self) -> str:
        return f"coldforge.Shards({self.path!r})"


class PairSampler(_Reopened):
    """Labelled pairs exactly as `coldforge pairs` draws them, over a set manifest or a shard folder.

    `sampler.epoch(e)` gives epoch `e`'s pairs as (a_key, b_key, label) tuples in `coldforge pairs`'s
    order; `task="room"` labels 0 (same room) / 1, `task="pose"` distance / K_b within a room and 1 across.
    With `plan`, the pools are every variant of that plan of every panorama (keys SOURCE-vNNN).
    """

    _native_type = _native.PairSampler

    def __init__(
        self,
        source: "str | _os.PathLike[str]",
        task: str = "room",
        same: float = 0.5,
        seed: int = 0,
        kb: Optional[float] = None,
        count: Optional[int] = None,
        with_: "Optional[str | _os.PathLike[str]]" = None,
        allow_self: bool = False,
        plan: Optional[str] = None,
        plan_seed: int = 1,
    ) -> None:
        _share("same", same)
        args = dict(
            source=_os.fspath(source),
            task=task,
            same=same,
            seed=_nonnegative("seed", seed),
            kb=kb,
            count=None if count is None else _positive("count", count),
            with_=None if with_ is None else _os.fspath(with_),
            allow_self=allow_self,
            plan=plan,
            plan_seed=_nonnegative("plan_seed", plan_seed),
        )
        super().__init__(**args)

    def __len__(self) -> int:
        return len(self._open())

    @property
    def k_b(self) -> float:
        """The K_b (metres) the pose labels are divided by."""
        return self._open().k_b

    @property
    def k_b_from(self) -> str:
        """Where K_b came from (the argument, or the file that recorded the building's)."""
        return self._open().k_b_from

    def epoch(self, epoch: int) -> Iterator[Tuple[str, str, float]]:
        """Epoch `epoch`'s pairs as (a_key, b_key, label) tuples, in `coldforge pairs`'s order."""
        return iter(self._open().epoch(_nonnegative("epoch", epoch)))

    def epoch_arrays(self, epoch: int):
        """Epoch `epoch` as (first indices, second indices, labels) NumPy arrays into `keys(0)`/`keys(1)`."""
        return self._open().epoch_arrays(_nonnegative("epoch", epoch))

    def keys(self, which: int = 0) -> list:
        """The image keys of the first (`which=0`) or second (`which=1`) pool, in index order."""
        return self._open().keys(which)

    def __repr__(self) -> str:
        a = self._args
        return f"coldforge.PairSampler({a['source']!r}, task={a['task']!r}, same={a['same']}, seed={a['seed']})"


def _share(name: str, value: Any) -> float:
    """`value` as a share from 0 to 1, or a TypeError / ValueError naming the argument."""
    if isinstance(value, bool) or not isinstance(value, (int, float, _np.integer, _np.floating)):
        raise TypeError(f"{name}={value!r}: give a number from 0 to 1")
    if not 0.0 <= float(value) <= 1.0:
        raise ValueError(f"{name}={value}: give a number from 0 to 1 (0.5 = half the pairs from the same room)")
    return float(value)


def _positive(name: str, value: Any) -> int:
    """`value` as a whole number ≥ 1, or a TypeError / ValueError naming the argument."""
    value = _nonnegative(name, value)
    if value == 0:
        raise ValueError(f"{name}=0: give a number ≥ 1")
    return value


def _nonnegative(name: str, value: Any) -> int:
    """`value` as a whole number ≥ 0, or a TypeError / ValueError naming the argument."""
    if isinstance(value, bool) or not isinstance(value, (int, _np.integer)):
        raise TypeError(f"{name}={value!r}: give a whole number")
    if value < 0:
        raise ValueError(f"{name}={value}: give a number ≥ 0")
    return int(value)


class PairDataset:
    """A map-style dataset of labelled pairs for PyTorch (or anything that indexes).

    `dataset[i] -> (a, b, label)`: the two images as float32 3 x H x W arrays in [0, 1] at `size`
    (H, W) — the coldforge trainer's own conversion (area-averaged; ImageNet-normalised with
    `imagenet=True`) — and the label as a float32; torch tensors with `as_tensor=True`. With
    `dtype="uint8"` the images are the same area average rounded to uint8 (the pixels themselves at the
    shards' own size): a quarter of the bytes through a DataLoader's worker queues, to be converted
    (`x.float() / 255`, normalised) where the batch is used, on a GPU say. Epoch `e`'s pairs
    are `PairSampler(...).epoch(e)`; `set_epoch(e)` moves on. The pairs depend only on the arguments and
    the epoch, never on the worker count, so a DataLoader with any `num_workers` and a
    DistributedSampler over any number of ranks see the same pairs. With `plan` ("paper", "small" or a
    plan file) the images are that plan's variants made on the fly (`source` a panorama manifest), the
    same pixels `materialize` stores. `transform`, if given, is applied to each image array (after the
    conversion) before the tensor is made.
    """

    def __init__(
        self,
        source: "str | _os.PathLike[str]",
        task: str = "room",
        same: float = 0.5,
        seed: int = 0,
        epoch: int = 0,
        size: Tuple[int, int] = (128, 512),
        transform: Optional[Callable[[Any], Any]] = None,
        kb: Optional[float] = None,
        count: Optional[int] = None,
        plan: Optional[str] = None,
        plan_seed: int = 1,
        imagenet: bool = False,
        as_tensor: bool = False,
        dtype: str = "float32",
        skip_bad_samples: bool = False,
    ) -> None:
        if not isinstance(size, (tuple, list)) or len(size) != 2:
            raise ValueError(f"size={size!r}: give (H, W), both whole numbers ≥ 1")
        self.source = _os.fspath(source)
        self.size = (_positive("size[0]", size[0]), _positive("size[1]", size[1]))
        self.transform = transform
        if dtype not in ("float32", "uint8"):
            raise ValueError(f"dtype {dtype!r}: give 'float32' or 'uint8'")
        if dtype == "uint8" and imagenet:
            raise ValueError("imagenet=True normalises to floats: give dtype='float32' with it")
        self.imagenet = imagenet
        self.as_tensor = as_tensor
        self.skip_bad_samples = bool(skip_bad_samples)
        #: With `skip_bad_samples`, the (key, error) of each image this process could not read.
        self.skipped: List[Tuple[str, str]] = []
        self.dtype = dtype
        self._sampler_args = dict(
            task=task, same=same, seed=seed, kb=kb, count=count, plan=plan, plan_seed=plan_seed
        )
        self._plan = plan
        self._plan_seed = plan_seed
        # The epoch lives in shared memory, which DataLoader worker processes inherit: `set_epoch` in
        # the main process is seen by persistent workers too (they keep the dataset they were given).
        self._epoch = _mp.RawValue("q", _nonnegative("epoch", epoch))
        self._sampler: Optional[PairSampler] = PairSampler(self.source, **self._sampler_args)
        self._images: Optional[_native.Images] = None
        self._pairs: Optional[tuple] = None
        self._pairs_epoch: Optional[int] = None
        self._len = len(self._sampler)

    def set_epoch(self, epoch: int) -> None:
        """Moves to epoch `epoch`: every later item, in this process and in DataLoader workers (persistent
        ones included, which read the epoch from shared memory), is a pair of that epoch. Call it before
        iterating the loader for the epoch."""
        self._epoch.value = _nonnegative("epoch", epoch)

    @property
    def epoch(self) -> int:
        """The current epoch."""
        return self._epoch.value

    @property
    def k_b(self) -> float:
        """The sampler's K_b (metres)."""
        return self._open_sampler().k_b

    def __len__(self) -> int:
        return self._len

    def _open_sampler(self) -> PairSampler:
        if self._sampler is None:
            self._sampler = PairSampler(self.source, **self._sampler_args)
        return self._sampler

    def _epoch_pairs(self) -> tuple:
        epoch = self._epoch.value
        if self._pairs is None or self._pairs_epoch != epoch:
            sampler = self._open_sampler()
            a, b, labels = sampler.epoch_arrays(epoch)
            self._pairs = (sampler.keys(0), sampler.keys(1), a, b, labels)
            self._pairs_epoch = epoch
        return self._pairs

    def pair(self, index: int) -> Tuple[str, str, float]:
        """The keys and label of pair `index` of the current epoch."""
        if not 0 <= index < self._len:
            raise IndexError(f"pair {index} of {self._len}")
        first, second, a, b, labels = self._epoch_pairs()
        return first[int(a[index])], second[int(b[index])], float(labels[index])

    def __getitem__(self, index: int):
        return self.__getitems__([index])[0]

    def __getitems__(self, indices: Sequence[int]) -> List[tuple]:
        """Pairs `indices` at once (PyTorch's DataLoader calls this for each batch): one call into the
        library reads and converts every image of the batch, each distinct one once, with the GIL
        released. The items are views of one batch array per side."""
        pairs = []
        for index in indices:
            if isinstance(index, bool) or not isinstance(index, (int, _np.integer)):
                raise TypeError(f"index {index!r}: give a whole number")
            index = int(index)
            if index < 0:
                index += self._len
            pairs.append(self.pair(index))
        if self._images is None:
            self._images = _native.Images(self.source, self._plan, self._plan_seed)
        keys = [p[0] for p in pairs] + [p[1] for p in pairs]
        try:
            batch = self._images.inputs(keys, self.size, self.imagenet, self.dtype == "uint8")
        except ValueError:
            # A damaged image (a missing key stays a KeyError): as `train --skip-bad-samples`, its pairs
            # are left out of the batch and reported; without the option, the error stands.
            if not self.skip_bad_samples:
                raise
            pairs = self._readable(pairs)
            keys = [p[0] for p in pairs] + [p[1] for p in pairs]
            batch = self._images.inputs(keys, self.size, self.imagenet, self.dtype == "uint8")
        n = len(pairs)
        if self.as_tensor:
            import torch
        items = []
        for i, (_, _, label) in enumerate(pairs):
            a, b = batch[i], batch[n + i]
            if self.as_tensor:
                # The tensors first, so that `transform` gets what the items hold.
                a, b = torch.as_tensor(a), torch.as_tensor(b)
            if self.transform is not None:
                a, b = self.transform(a), self.transform(b)
            if self.as_tensor:
                items.append((a, b, torch.tensor(label, dtype=torch.float32)))
            else:
                items.append((a, b, _np.float32(label)))
        return items

    def _readable(self, pairs: List[tuple]) -> List[tuple]:
        """The pairs whose two images can be read; each image that cannot is warned of and listed in
        `skipped`. A batch with none left is an error naming its images."""
        import warnings

        bad = {}
        for key in {k for p in pairs for k in p[:2]}:
            try:
                self._images.load(key)
            except ValueError as e:
                bad[key] = str(e)
        for key, error in sorted(bad.items()):
            self.skipped.append((key, error))
            warnings.warn(f"coldforge: left out of the batch (skip_bad_samples): {key}: {error}", stacklevel=3)
        kept = [p for p in pairs if p[0] not in bad and p[1] not in bad]
        if not kept:
            raise ValueError(f"every pair of the batch has a damaged image ({', '.join(sorted(bad))}): "
                             "run `coldforge verify` on the shard folder")
        return kept

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_sampler"] = None
        state["_images"] = None
        state["_pairs"] = None
        state["_pairs_epoch"] = None
        # Shared memory goes only to a process being started (a DataLoader worker); anything else
        # (a file, another machine) gets the epoch's number.
        if _mp_context.get_spawning_popen() is None:
            state["_epoch"] = self._epoch.value
        return state

    def __setstate__(self, state: dict) -> None:
        if isinstance(state["_epoch"], int):
            state["_epoch"] = _mp.RawValue("q", state["_epoch"])
        self.__dict__.update(state)

    def __repr__(self) -> str:
        return (
            f"coldforge.PairDataset({self.source!r}, task={self._sampler_args['task']!r}, "
            f"epoch={self.epoch}, size={self.size}, pairs={self._len})"
        )


class PairLoader:
    """Batches of labelled pairs made by coldforge's own threads — the loader `coldforge train` runs —
    and handed to the training loop without a copy: no DataLoader, no worker processes.

        loader = coldforge.PairLoader("shards", task="pose", batch_size=16, size=(128, 512), dtype="uint8")
        for epoch in range(epochs):
            loader.set_epoch(epoch)
            for a, b, label in loader:   # N x 3 x H x W (torch tensors with as_tensor=True), N float32
                ...

    The same pairs and labels, in the same order, as `PairSampler(...).epoch(epoch)` and `PairDataset`
    with the same arguments (with `rank` / `world_size`: every `world_size`-th pair from the `rank`-th,
    the ranks' parts disjoint and together the epoch). A batch is the same whatever `threads` and
    `prefetch` are. The arrays lie in the loader's memory: a batch's buffer is reused once every array
    over it is gone, and one kept longer (appended to a list, say) keeps its buffer, the loader making
    another. An error in a loader thread (a damaged shard, a missing file) is raised at the batch it
    belongs to. Leaving the loop, `del`, an exception or Ctrl-C stops the threads (docs/python.md).
    With `cache="decoded"`, decoded images are kept across epochs up to `cache_bytes` of pixels (an
    image not kept is decoded again, with the same pixels): later epochs of a set that fits run at
    memory speed.
    """

    def __init__(
        self,
        source: "str | _os.PathLike[str]",
        task: str = "room",
        same: float = 0.5,
        seed: int = 0,
        epoch: int = 0,
        batch_size: int = 16,
        size: Tuple[int, int] = (128, 512),
        dtype: str = "float32",
        imagenet: bool = False,
        plan: Optional[str] = None,
        plan_seed: int = 1,
        kb: Optional[float] = None,
        count: Optional[int] = None,
        rank: int = 0,
        world_size: int = 1,
        drop_last: bool = False,
        threads: Optional[int] = None,
        prefetch: int = 2,
        as_tensor: bool = True,
        skip_bad_samples: bool = False,
        cache: Optional[str] = None,
        cache_bytes: int = 4 << 30,
    ) -> None:
        self.source = _os.fspath(source)
        self.size = (_positive("size[0]", size[0]), _positive("size[1]", size[1]))
        self.batch_size = _positive("batch_size", batch_size)
        self.dtype = dtype
        self.as_tensor = as_tensor
        #: With `skip_bad_samples`, the (key, error) of each image left out so far.
        self.skipped: List[Tuple[str, str]] = []
        self._native = _native.PairLoader(
            self.source,
            task,
            _share("same", same),
            _nonnegative("seed", seed),
            _nonnegative("epoch", epoch),
            self.batch_size,
            self.size,
            dtype,
            bool(imagenet),
            plan,
            _nonnegative("plan_seed", plan_seed),
            kb,
            None if count is None else _positive("count", count),
            _nonnegative("rank", rank),
            _positive("world_size", world_size),
            bool(drop_last),
            None if threads is None else _positive("threads", threads),
            _positive("prefetch", prefetch),
            bool(skip_bad_samples),
            cache,
            _nonnegative("cache_bytes", cache_bytes),
        )
        self._torch = None
        if as_tensor:
            import torch

            self._torch = torch

    def set_epoch(self, epoch: int) -> None:
        """Moves to epoch `epoch`: the next iteration gives its pairs."""
        self._native.set_epoch(_nonnegative("epoch", epoch))

    @property
    def epoch(self) -> int:
        """The current epoch."""
        return self._native.epoch

    @property
    def k_b(self) -> float:
        """The sampler's K_b (metres)."""
        return self._native.k_b

    def __len__(self) -> int:
        """Batches of an epoch for this rank."""
        return len(self._native)

    def pairs(self) -> List[Tuple[str, str, float]]:
        """(a_key, b_key, label) of this rank's pairs of the current epoch, in batch order."""
        return self._native.pairs()

    def buffers(self) -> int:
        """Batch buffers the running epoch has made: the prefetch depth plus those still held."""
        return self._native.buffers()

    def cached(self) -> Tuple[int, int]:
        """(images, bytes) the decoded cache keeps (`cache="decoded"`); (0, 0) without one."""
        return self._native.cached()

    def __iter__(self) -> Iterator[tuple]:
        native = self._native
        native.start()
        h, w = self.size
        dtype = _np.uint8 if self.dtype == "uint8" else _np.float32
        try:
            while True:
                made = native.next_batch()
                if made is None:
                    return
                a, b, labels, n, skipped = made
                if skipped:
                    import warnings

                    self.skipped.extend(skipped)
                    for key, error in skipped:
                        warnings.warn(f"coldforge: left out of the batch (skip_bad_samples): {key}: {error}", stacklevel=2)
                a = _np.frombuffer(a, dtype=dtype).reshape(n, 3, h, w)
                b = _np.frombuffer(b, dtype=dtype).reshape(n, 3, h, w)
                labels = _np.frombuffer(labels, dtype=_np.float32)
                if self._torch is not None:
                    t = self._torch.from_numpy
                    a, b, labels = t(a), t(b), t(labels)
                yield a, b, labels
                # Only the loop holds the batch now: its buffer goes back as soon as the loop lets go.
                del made, a, b, labels
        finally:
            # A loop left early, an exception in it, or the generator collected: the threads stop.
            native.stop()

    def __repr__(self) -> str:
        return f"coldforge.PairLoader({self.source!r}, epoch={self.epoch}, batch_size={self.batch_size}, batches={len(self)})"
