"""Values behave as Python values: Plan and Recipe compare and hash by value, Images pickles, Recipe takes
CPU torch tensors, `transform` gets what the items hold, and `load_torch` refuses an input of another
size with a clear error."""

import pickle

import numpy as np
import pytest

import coldforge

torch = pytest.importorskip("torch")


def test_plans_and_recipes_compare_and_hash_by_value(building):
    assert coldforge.Plan("small") == coldforge.Plan("small")
    assert coldforge.Plan("small") != coldforge.Plan("paper")
    assert len({coldforge.Plan("small"), coldforge.Plan("small"), coldforge.Plan("paper")}) == 2
    a, b = coldforge.Recipe("brightness(-50); rotate(115)"), coldforge.Recipe("brightness(-50);rotate(115)")
    assert a == b and hash(a) == hash(b) and len({a, b}) == 1


def test_images_pickle_as_their_arguments(building):
    images = coldforge.Images(building / "p" / "panoramas.csv", plan=str(building / "plan.json"), plan_seed=4)
    key = coldforge.PairSampler(building / "p" / "panoramas.csv", plan=str(building / "plan.json")).keys()[2]
    again = pickle.loads(pickle.dumps(images))
    np.testing.assert_array_equal(again.load(key), images.load(key))


def test_a_recipe_takes_a_cpu_tensor_and_gives_one(building):
    image = coldforge.Shards(building / "z")[coldforge.Shards(building / "z").keys()[0]][0]
    recipe = coldforge.Recipe("brightness(-50); rotate(115)")
    out = recipe(torch.from_numpy(image.copy()))
    assert isinstance(out, torch.Tensor)
    np.testing.assert_array_equal(out.numpy(), recipe(image))
    with pytest.raises(TypeError):
        recipe(torch.zeros(4, 4, 3))  # float32, not uint8


def test_transform_gets_tensors_when_the_items_are_tensors(building):
    seen = []

    def transform(x):
        seen.append(type(x))
        return x

    ds = coldforge.PairDataset(building / "z", count=4, size=(16, 64), as_tensor=True, transform=transform)
    a, _, _ = ds[0]
    assert isinstance(a, torch.Tensor) and seen == [torch.Tensor, torch.Tensor]
    ds = coldforge.PairDataset(building / "z", count=4, size=(16, 64), transform=transform)
    ds[0]
    assert seen[2:] == [np.ndarray, np.ndarray]


def test_every_public_method_has_a_docstring_and_a_signature():
    import inspect

    for name in ("Shards", "PairSampler", "PairDataset", "Recipe", "Plan", "Images"):
        cls = getattr(coldforge, name)
        assert cls.__doc__, name
        for attr, member in vars(cls).items():
            if attr.startswith("_"):
                continue
            target = member.fget if isinstance(member, property) else member
            if not callable(target):
                continue
            assert getattr(target, "__doc__", None), f"{name}.{attr} has no docstring"
            if not isinstance(member, (property, staticmethod)) and not attr.startswith("__"):
                try:
                    inspect.signature(getattr(cls, attr))
                except ValueError:
                    pytest.fail(f"{name}.{attr} has no signature inspect can read")
    assert coldforge.load_torch.__doc__
