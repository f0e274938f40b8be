"""The benchmark's camera shifts: render styles never trained on, and the scene scaled / turned in the frame."""
import numpy as np
import pytest

from lhd.geometry.grid import world_to_grid
from lhd.scenes.camera import camera_picture, frame_boxes
from lhd.scenes.geometry import Box, rasterise_boxes
from lhd.scenes.objects import ObjectInstance, kind
from lhd.scenes.render import CAMERA_STYLES, PAPER_STYLES, render

BOXES = (Box(0.0, 0.0, 0.1, 1.2),)
OBJECTS = (ObjectInstance("apple", 0.5, 0.5), ObjectInstance("pear", -0.5, -0.4))


@pytest.mark.parametrize("shape", [(64, 64), (48, 64)])
def test_camera_styles_degrade_the_default_picture(shape):
    ref = render(BOXES, OBJECTS, shape, seed=2).astype(float)
    for st in CAMERA_STYLES:
        x = render(BOXES, OBJECTS, shape, seed=2, style=st).astype(float)
        assert x.shape == ref.shape and np.abs(x - ref).mean() > 1.0, st
    assert set(CAMERA_STYLES).isdisjoint(PAPER_STYLES)
    vig = render(BOXES, OBJECTS, shape, seed=2, style="vignette").astype(float)
    assert vig[0, 0].sum() < 0.5 * ref[0, 0].sum() and vig[shape[0] // 2, 2].sum() > 0.6 * ref[shape[0] // 2, 2].sum()


def test_clutter_adds_blobs_in_the_objects_colours_off_the_icons():
    ref = render(BOXES, OBJECTS, (64, 64), seed=5)
    x = render(BOXES, OBJECTS, (64, 64), seed=5, style="clutter")
    changed = (x != ref).any(-1)
    colours = {k.colour for k in map(kind, ("apple", "banana", "grape", "orange", "lemon", "pear", "cherry",
                                            "watermelon", "blueberry", "strawberry", "mug", "box"))}
    assert sum(tuple(p) in colours for p in x[changed]) > 10                 # irregular blobs in catalogue colours
    for o in OBJECTS:                                                        # the icons are left as they were
        r, c = np.round(world_to_grid(np.array(o.position), (64, 64))).astype(int)
        assert (x[r - 1:r + 2, c - 1:c + 2] == ref[r - 1:r + 2, c - 1:c + 2]).all()


def test_frame_geometry_and_picture_follow_the_similarity():
    small = rasterise_boxes(frame_boxes(BOXES, 0.8, 0.0), (64, 64))
    assert not small[:, :5].any() and not small[32, 20]                     # beyond the map: more floor
    assert small[32, 31] or small[32, 32]                                    # the wall, at the centre
    assert not small[:14, 30:34].any() and small[20, 30:34].any()           # y <= 0.6 -> 0.48: from row 16
    turned = rasterise_boxes(frame_boxes(BOXES, 1.0, 5.0), (64, 64))
    top, bottom = np.nonzero(turned[14, 20:44])[0].mean(), np.nonzero(turned[50, 20:44])[0].mean()
    assert top < bottom - 1                                                  # turned anticlockwise: top leans left
    objs = (ObjectInstance("apple", 0.6, 0.5),)
    for scale, angle in ((1.25, 0.0), (1.0, 5.0), (0.8, 0.0)):
        img = camera_picture(BOXES, objs, scale, angle, seed=1)
        assert img.shape == (64, 64, 3) and img.dtype == np.uint8
        r, c = np.round(world_to_grid(np.array([0.6, 0.5]), (64, 64))).astype(int)
        np.testing.assert_allclose(img[r, c], kind("apple").colour, atol=40)  # the icon where the frame puts it
