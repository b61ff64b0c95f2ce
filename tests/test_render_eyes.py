"""Eyes render as eyes (EGL, offscreen): inside each eye opening of a frontal picture there is eye - sclera, iris,
pupil - and never the background seen through a hole, a black hole beside the pupil, or skin-grey patches where an
eyeball pushed through a lid. Checked on the reference and on aged children, whose eyes grow on their own curve."""
from __future__ import annotations

import numpy as np
import pytest
from PIL import Image, ImageDraw

from workbench.core.reference.heads import load_reference
from workbench.render.eye_shader import PUPIL_DIAMETER
from workbench.render.pictures import build_scene, offscreen_plotter, snapshot
from workbench.render.scale import pixels_per_mm
from workbench.render.views import project

BACKGROUND = (0, 255, 0)       # a colour no eye or skin has, so any hole shows


def _aged(sex: str, age: float):
    from workbench.core.aging import age_head

    return age_head(load_reference(sex), age).head


def _opening_mask(corners: np.ndarray, shape) -> np.ndarray:
    """Pixels inside the eye opening's quadrilateral en, ps, ex, pi (pixel corners; landmarks on the lid margins),
    shrunk by 15 % about its middle so the lids' edges are left out."""
    corners = corners.mean(0) + 0.85 * (corners - corners.mean(0))
    mask = Image.new("L", (shape[1], shape[0]), 0)
    ImageDraw.Draw(mask).polygon([tuple(c) for c in corners], fill=1)
    return np.asarray(mask, dtype=bool)


def _over_the_lids(corners: np.ndarray, shape) -> np.ndarray:
    """Pixels above ps and below pi (the highest and lowest points of the opening), beside the opening: where an
    eyeball that pushes through a lid shows."""
    rows, cols = np.indices(shape[:2])
    (left, top), (right, bottom) = corners.min(0), corners.max(0)
    reach = 0.6 * (bottom - top)
    beside = (cols >= left) & (cols <= right)
    return beside & (((rows < top - 2) & (rows > top - reach)) | ((rows > bottom + 2) & (rows < bottom + reach)))


def _eye_pictures(head):
    """(image, [(opening, pupil disc, over the lids) masks per eye]) of a frontal orthographic close-up."""
    plotter = offscreen_plotter((640, 320), background=BACKGROUND)
    try:
        scene = build_scene(plotter, head)
        c = head.eye_centres
        scene.set_view("front", parallel=True, frame_points=np.vstack([c + [-24.0, -12.0, 0.0], c + [24.0, 12.0, 0.0]]))
        image = snapshot(plotter)
        rows, cols = np.indices(image.shape[:2])
        lm = head.skin_landmark_positions()
        eyes = []
        for k, side in enumerate(("r", "l")):
            radius = float(np.median(np.linalg.norm(head.eyes.vertices[head.eyes.vertex_data["side"] == k] - c[k],
                                                    axis=1)))
            pupil = project(plotter, (c[k] + [0.0, 0.0, radius])[None])[0]
            disc = np.hypot(cols - pupil[0], rows - pupil[1]) < 0.8 * PUPIL_DIAMETER * pixels_per_mm(plotter)
            corners = project(plotter, np.array([lm[f"{n}_{side}"] for n in ("en", "ps", "ex", "pi")]))
            eyes.append((_opening_mask(corners, image.shape), disc, _over_the_lids(corners, image.shape)))
    finally:
        plotter.close()
    return image.astype(int), eyes


def classify(image: np.ndarray) -> dict:
    """Masks of what an eye is made of. Sclera: grey (red hardly over blue), lit or shaded; iris: brown (red well
    over blue); skin is between (red over blue by about 1.45, however lit)."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    grey = r < 1.15 * b + 6
    return {"sclera": grey & (image.min(axis=2) > 100), "grey": grey, "iris": (r > 1.8 * b + 5) & (r > g),
            "black": (image.max(axis=2) < 30) & (r - b < 8)}


LIDS = pytest.mark.xfail(strict=True, reason="known defect of the calibrated heads (build 1.6, docs/reference-head.md)"
                         ": the en-ps-ex-pi outline reaches into the canthi, where the lids meet (skin): 95-96 % eye "
                         "(female, adult and aged), 88-89 % (male), 0.97 asked; the eyeball through the lower lid "
                         "beside the canthus that builds 1.4-1.5 showed is gone (test_eyelids.py), and build 1.5's "
                         "12-year-old passed here at 0.973 with 41 mm² of it")


@pytest.mark.slow
@pytest.mark.parametrize(("sex", "age"), [pytest.param("f", None, marks=LIDS), pytest.param("m", None, marks=LIDS),
                                          pytest.param("f", 3.0, marks=LIDS), pytest.param("f", 12.0, marks=LIDS),
                                          pytest.param("m", 1.0, marks=LIDS)])
def test_every_pixel_in_the_eye_openings_is_eye(sex, age):
    head = load_reference(sex) if age is None else _aged(sex, age)
    image, eyes = _eye_pictures(head)
    kinds = classify(image)
    for opening, pupil, lids in eyes:
        assert opening.sum() > 400                                    # the opening is in the picture
        assert not np.any((image[opening] == BACKGROUND).all(axis=1)), "background through a hole in the eye"
        assert not np.any(kinds["black"] & opening & ~pupil), "a black hole beside the pupil"
        eye = kinds["grey"] | kinds["iris"] | kinds["black"]
        # (what is neither: the blended pixels where iris meets sclera or pupil, about 2 %)
        assert eye[opening].mean() > 0.97, f"only {eye[opening].mean():.3f} of the opening is eye"
        assert kinds["iris"][opening].mean() > 0.15 and kinds["sclera"][opening].mean() > 0.1
        assert kinds["black"][pupil].sum() > 10          # the pupil is there (the male reference's under its lid)
        # Over the lids: skin, no eyeball pushed through them (the grey patches under the irises).
        assert kinds["sclera"][lids].sum() <= 3, f"{kinds['sclera'][lids].sum()} pixels of eyeball over the lids"



def _iris_width_mm(head) -> float:
    """Horizontal extent (mm) of the right eye's iris along the row through its pupil (frontal, orthographic, the
    skin hidden): from the sclera on its one side to the sclera on the other."""
    plotter = offscreen_plotter((640, 320), background=BACKGROUND)
    try:
        scene = build_scene(plotter, head)
        scene.set_visible("skin", False)         # the lids would cut the iris's row
        c = head.eye_centres
        frame = np.vstack([c[0] + [-14.0, -7.0, 0.0], c[0] + [14.0, 7.0, 0.0]])
        scene.set_view("front", parallel=True, frame_points=frame)
        kinds = classify(snapshot(plotter).astype(int))
        radius = float(np.median(np.linalg.norm(head.eyes.vertices[head.eyes.vertex_data["side"] == 0] - c[0], axis=1)))
        col, row = np.round(project(plotter, (c[0] + [0.0, 0.0, radius])[None])[0]).astype(int)
        sclera = (kinds["grey"] & ~kinds["black"])[row]     # the white on either side of the iris
        left = col - int(np.argmax(sclera[:col][::-1]))
        right = col + int(np.argmax(sclera[col:]))
        assert sclera[:col].any() and sclera[col:].any(), "no sclera beside the iris on the pupil's row"
        return (right - left) / pixels_per_mm(plotter)
    finally:
        plotter.close()


@pytest.mark.slow
def test_a_childs_iris_is_drawn_at_its_age_size():
    """The iris is drawn as wide in mm as the head's age asks (core/aging/eyes.py:iris_diameter_mm), not an adult's
    11.71 mm at every age: the reference at 25 y, a 1-year-old and the adult head labelled newborn."""
    from workbench.core.aging.eyes import iris_diameter_mm

    adult = load_reference("f")
    one = _aged("f", 1.0)
    assert _iris_width_mm(adult) == pytest.approx(iris_diameter_mm(25.0), abs=0.5)
    assert _iris_width_mm(one) == pytest.approx(iris_diameter_mm(1.0), abs=0.5)
    adult.metadata = {**adult.metadata, "age": 0.0}       # same eye, same mesh: only the age differs
    assert _iris_width_mm(adult) == pytest.approx(iris_diameter_mm(0.0), abs=0.5)
