"""lhd.scenes.picture.flat_field: uneven light divided out, even light left alone, no floor no change;
richardson_lucy: a Gaussian blur undone."""
import numpy as np

from lhd.geometry.grid import cell_centres
from lhd.scenes.families import variant_boxes
from lhd.scenes.geometry import rasterise_boxes
from lhd.scenes.objects import ObjectInstance
from lhd.scenes.picture import flat_field, floor_mask, richardson_lucy
from lhd.scenes.render import render

OBJECTS = (ObjectInstance("apple", 0.5, 0.5), ObjectInstance("mug", -0.5, -0.4))


def picture(family="room", seed=3):
    return render(variant_boxes(family, 2), OBJECTS, (64, 64), seed=seed)


def lit(image, spot=(0.3, -0.2)):
    """The picture under a lamp: 0.45 at the corners of the room to 1.35 under the spot."""
    c = cell_centres(image.shape[:2])
    d2 = (c[..., 0] - spot[0]) ** 2 + (c[..., 1] - spot[1]) ** 2
    return np.clip(image * (0.45 + 0.9 * np.exp(-d2 / (2 * 0.35 ** 2)))[..., None], 0, 255).astype(np.uint8)


def error_after_best_gain(image, clean):
    x, y = image.astype(float), clean.astype(float)
    return np.abs((x * y).sum() / (x * x).sum() * x - y).mean()


def test_a_lamp_spot_is_divided_out():
    for family in ("room", "shelf", "conveyor", "drop_region"):
        clean = picture(family)
        spotted = lit(clean)
        assert error_after_best_gain(flat_field(spotted), clean) < 0.3 * error_after_best_gain(spotted, clean)


def test_an_evenly_lit_picture_reaches_the_network_as_it_is():
    for family in ("room", "shelf"):
        for style in ("default", "texture", "noise", "dark"):
            clean = render(variant_boxes(family, 2), OBJECTS, (64, 64), seed=1, style=style)
            assert flat_field(clean) is clean
    walls = rasterise_boxes(variant_boxes("room", 2), (64, 64))
    clean = picture()
    out = flat_field(lit(clean))                       # the walls stay walls under the lamp, corrected
    assert out[walls].mean() < 0.6 * out[~walls].mean()


def test_the_floor_is_the_common_colour_and_a_picture_without_one_is_left_alone():
    walls = rasterise_boxes(variant_boxes("room", 2), (64, 64))
    for seed in range(5):                       # other floor and wall colours
        mask = floor_mask(picture(seed=seed))
        assert mask[~walls].mean() > 0.9 and mask[walls].mean() < 0.05
    noise = np.random.default_rng(0).integers(0, 256, size=(48, 64, 3), dtype=np.uint8)
    assert np.array_equal(flat_field(noise), noise)


def test_richardson_lucy_undoes_a_gaussian_blur_and_leaves_sigma_zero_alone():
    from scipy import ndimage
    for family in ("room", "shelf"):
        clean = picture(family)
        blurred = np.round(ndimage.gaussian_filter(clean.astype(float), (1.2, 1.2, 0), mode="nearest")).astype(np.uint8)
        error = lambda x: np.abs(x.astype(float) - clean).mean()          # noqa: E731
        sharp = richardson_lucy(blurred, 1.2)
        assert sharp.dtype == np.uint8 and sharp.shape == clean.shape
        assert error(sharp) < 0.95 * error(blurred), (error(sharp), error(blurred))     # measured 0.91
        assert error(richardson_lucy(blurred, 1.2, iterations=1)) > error(sharp)     # the iterations matter
    assert richardson_lucy(clean, 0.0) is clean
