"""Teammates are masked by their body colour, under shading; pallets and shelves are not."""
import numpy as np

from testbed.perception.team_mask import team_mask
from testbed.perception.colour_detect import DISTRACTOR_COLOURS


def patch_image(colours, shade=1.0):
    img = np.zeros((20, 20 * len(colours), 3), np.uint8)
    for k, c in enumerate(colours):
        img[5:15, 20 * k + 5:20 * k + 15] = np.round(255 * shade * np.array(c[:3]))
    return img


def test_robot_colour_masked_distractors_not():
    colours = [DISTRACTOR_COLOURS["robot"], DISTRACTOR_COLOURS["pallet"], DISTRACTOR_COLOURS["shelf"],
               (0.8, 0.1, 0.1), (0.1, 0.7, 0.1)]
    for shade in (0.6, 1.0):   # TinyRenderer shades faces to 0.6-1.0 of their colour
        m = team_mask(patch_image(colours, shade))
        assert m[5:15, 5:15].all()                       # the robot patch
        assert m[:, :20].sum() <= 12 * 12                # grown by one pixel, no more
        assert not m[:, 20:].any()                       # pallet, shelf, red and green targets
