"""Recipe and Plan: the same pixels as `coldforge apply`, and as `materialize` stores them."""

import json

import numpy as np
import pytest
from PIL import Image

import coldforge
from conftest import cf

EFFECTS = [
    "brightness(-50)",
    "brightness(70)",
    "contrast(1.4)",
    "contrast(0.6)",
    "equalize",
    "sharpen",
    "blur",
    "saturation(0.5)",
    "rotate(115)",
    "light(shape=circle, cx=40, cy=12, size=20, peak=160, sign=+1)",
    "light(shape=square, cx=100, cy=20, size=15, peak=100, sign=-1)",
    "light(shape=trapezoid, cx=3, cy=2, size=25, peak=120, sign=+1, flipped=true)",
    "brightness(-50); light(shape=circle, cx=100, cy=60, size=40, peak=160, sign=-1); rotate(115)",
]


@pytest.fixture(scope="module")
def panorama(building):
    path = building / "pano.png"
    rows = (building / "p" / "panoramas.csv").read_text().splitlines()
    header = rows[0].split(",")
    first = dict(zip(header, rows[1].split(",")))
    Image.open(building / "p" / first["panorama"]).convert("RGB").save(path)
    return path


@pytest.mark.parametrize("text", EFFECTS)
def test_recipe_equals_coldforge_apply(building, panorama, text):
    cf("apply", "--recipe", text, panorama.name, "applied.png", cwd=building)
    want = np.asarray(Image.open(building / "applied.png").convert("RGB"))
    image = np.asarray(Image.open(panorama).convert("RGB"))
    recipe = coldforge.Recipe(text)
    got = recipe(image)
    assert got.dtype == np.uint8 and got.shape == image.shape
    np.testing.assert_array_equal(got, want)
    assert coldforge.Recipe.parse(str(recipe)) == recipe
    assert json.loads(recipe.to_json())


def test_recipe_takes_any_strided_array(panorama):
    image = np.asarray(Image.open(panorama).convert("RGB"))
    flipped = image[:, ::-1]  # not contiguous
    recipe = coldforge.Recipe("contrast(1.3); blur")
    np.testing.assert_array_equal(recipe(flipped), recipe(np.ascontiguousarray(flipped)))


def test_plan_recipes_are_the_ones_materialize_applied(building):
    shards = coldforge.Shards(building / "n")  # npy: the stored pixels are the augmented ones
    plan = coldforge.Plan(str(building / "plan.json"))
    assert plan.name == "mini" and plan.variants() == len(plan) == 5
    rows = (building / "p" / "panoramas.csv").read_text().splitlines()
    header = rows[0].split(",")
    files = {r["key"]: r["panorama"] for r in (dict(zip(header, line.split(","))) for line in rows[1:])}
    for key in shards.keys()[::9]:
        image, meta = shards[key]
        recipe = plan.recipe(meta["source"], meta["variant"], seed=meta["seed"], size=(32, 128))
        assert str(recipe) == meta["recipe_text"]
        source = np.asarray(Image.open(building / "p" / files[meta["source"]]).convert("RGB"))
        np.testing.assert_array_equal(recipe(source), image)
    assert coldforge.Plan("paper").variants() == 352


def test_bad_recipes_and_arrays_raise(panorama):
    with pytest.raises(ValueError, match="recipe `brightness\\(oops\\)`"):
        coldforge.Recipe("brightness(oops)")
    with pytest.raises(ValueError, match="wobble"):
        coldforge.Recipe("wobble(3)")
    recipe = coldforge.Recipe("blur")
    with pytest.raises(TypeError, match=r"shape \(H, W, 3\) and dtype uint8, got shape \[32, 128\]"):
        recipe(np.zeros((32, 128), np.uint8))
    with pytest.raises(TypeError, match="dtype float32|<f4"):
        recipe(np.zeros((32, 128, 3), np.float32))
    with pytest.raises(TypeError, match="got shape \\[32, 128, 4\\]"):
        recipe(np.zeros((32, 128, 4), np.uint8))
    with pytest.raises(TypeError, match="got list"):
        recipe([[1, 2, 3]])
    with pytest.raises(ValueError, match="no pixels"):
        recipe(np.zeros((0, 5, 3), np.uint8))
    with pytest.raises(ValueError, match="beyond the plan"):
        coldforge.Plan("small").recipe("x", 99)
    with pytest.raises(ValueError):
        coldforge.Plan("no-such-plan")
