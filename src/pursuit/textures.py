"""Natural-photograph textures for the moving plane.

The paper draws 20 training textures and a disjoint test set from the
TESTIMAGES collection of natural photographs, which needs a download. We use
the photographs that ship inside the scikit-image wheel (and one inside
matplotlib's), so that a fresh install trains with no network. The split is
fixed:

* ``TEST`` (4): textured natural photographs of everyday scenes, like the
  paper's TESTIMAGES test set; held out, used only by the test protocol (§5).
* ``TRAIN`` (13): every other bundled photograph: scenes, surface textures
  (brick, grass, gravel), documents, astronomy, microscopy, a retinal fundus.
  Variety here helps the bases generalise (paper §3.1).
* ``LOW_TEXTURE`` (1): ``rocket``, held out too, a probe of the model's stated
  limit rather than a test photograph: "In its current form, our model requires
  textured objects" (paper §4). A test photograph must be textured at the scale
  the fovea sees it: the median standard deviation of its 8x8 patches, rendered
  on the plane (:func:`median_patch_contrast`), at least ``MIN_TEST_CONTRAST``
  (1 % of the grey range). Measured: chelsea 0.032, coffee 0.032, grace_hopper
  0.016, motorcycle_left 0.070; rocket 0.003 (a plain night sky and one thin
  rocket). Until version 0.1 rocket was in ``TEST``; the criterion was stated
  after its results were known, so the README gives the numbers with it too.

Left out: ``clock`` (skimage's deliberately motion-blurred photograph: the blur
removes the horizontal texture that pan pursuit needs) and the synthetic images.
The stereo pair ``motorcycle_left``/``motorcycle_right`` contributes one view.
A folder of the user's own images may replace either set.

Every texture is greyscale ``float32`` in [0, 1].
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .config import TEXTURE_SETS

TRAIN: tuple[str, ...] = (
    "astronaut", "brick", "camera", "cell", "coins", "grass", "gravel", "hubble_deep_field",
    "immunohistochemistry", "moon", "page", "retina", "text",
)
TEST: tuple[str, ...] = ("chelsea", "coffee", "grace_hopper", "motorcycle_left")
LOW_TEXTURE: tuple[str, ...] = ("rocket",)
SETS = dict(zip(TEXTURE_SETS, (TRAIN, TEST, LOW_TEXTURE)))
MIN_TEST_CONTRAST = 0.01

MIN_SIDE = 96  # a texture must at least cover the coarse window at 1:1
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".pgm", ".ppm", ".webp")


class TextureError(ValueError):
    """A texture that cannot be used (the message names it)."""


def to_grey(image: np.ndarray, name: str = "image") -> np.ndarray:
    """Convert an image (grey, RGB or RGBA; uint8, uint16, bool or float) to float32 grey in [0, 1]."""
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] in (3, 4):
        img = img[..., :3]
        if img.dtype == np.uint8:
            img = img.astype(np.float32) / 255.0
        elif img.dtype == np.uint16:
            img = img.astype(np.float32) / 65535.0
        img = img.astype(np.float32) @ np.array([0.299, 0.587, 0.114], np.float32)
    elif img.ndim != 2:
        raise TextureError(f"texture {name}: expected a 2-D grey or 3-D colour image, got shape {img.shape}")
    elif img.dtype == np.uint8:
        img = img.astype(np.float32) / 255.0
    elif img.dtype == np.uint16:
        img = img.astype(np.float32) / 65535.0
    img = img.astype(np.float32)
    if not np.all(np.isfinite(img)):
        raise TextureError(f"texture {name}: contains NaN or infinite values")
    lo, hi = float(img.min()), float(img.max())
    if hi > 1.0 or lo < 0.0:  # float images of other ranges: rescale
        img = (img - lo) / (hi - lo) if hi > lo else np.zeros_like(img)
    return np.ascontiguousarray(img)


def check_texture(img: np.ndarray, name: str) -> np.ndarray:
    if min(img.shape) < MIN_SIDE:
        raise TextureError(f"texture {name}: {img.shape[1]}x{img.shape[0]} px is smaller than "
                           f"the {MIN_SIDE}px minimum")
    if float(img.max() - img.min()) < 1e-3:
        raise TextureError(f"texture {name}: the image is constant; motion cannot be seen on it")
    return img


def bundled(name: str) -> np.ndarray:
    """One of the bundled photographs by name, as float32 grey."""
    if name == "grace_hopper":
        import matplotlib.cbook
        from matplotlib.image import imread

        with matplotlib.cbook.get_sample_data("grace_hopper.jpg") as f:
            img = imread(f)
    elif name == "motorcycle_left":
        import skimage.data

        img = skimage.data.stereo_motorcycle()[0]
    else:
        import skimage.data

        fn = getattr(skimage.data, name, None)
        if fn is None:
            raise TextureError(f"texture {name!r} is not a bundled image")
        img = fn()
    return check_texture(to_grey(img, name), name)


def read_image(path: str | Path) -> np.ndarray:
    """Read one image file as float32 grey; a clear TextureError if it cannot be used."""
    import cv2

    path = Path(path)
    data = cv2.imread(str(path), cv2.IMREAD_UNCHANGED) if path.is_file() else None
    if data is None:
        raise TextureError(f"texture {path}: cannot be read as an image")
    if data.ndim == 3:
        data = data[..., 2::-1] if data.shape[2] >= 3 else data[..., 0]
    return check_texture(to_grey(data, str(path)), str(path))


def median_patch_contrast(img: np.ndarray, plane_px: int = 514, n: int = 4000, seed: int = 0) -> float:
    """The median standard deviation of ``n`` random 8x8 patches of a texture resized to
    the plane's width in pixels at the image centre (2 m at 1 m seen with f = 257 px)."""
    import cv2

    h = max(8, round(img.shape[0] * plane_px / img.shape[1]))
    r = cv2.resize(img, (plane_px, h), interpolation=cv2.INTER_AREA)
    rng = np.random.default_rng(seed)
    ys, xs = rng.integers(0, r.shape[0] - 7, n), rng.integers(0, r.shape[1] - 7, n)
    return float(np.median([r[y:y + 8, x:x + 8].std() for y, x in zip(ys, xs)]))


def set_names(which: str) -> list[str]:
    """The names of a set's textures, in :func:`load_set`'s order (file names for a folder)."""
    if which in SETS:
        return list(SETS[which])
    return [p.name for p in _image_files(Path(which))]


def _image_files(folder: Path) -> list[Path]:
    """The image files of a folder, sorted (the order of :func:`load_set` and :func:`set_names`)."""
    if not folder.is_dir():
        raise TextureError(f"texture folder {folder} does not exist")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise TextureError(f"texture folder {folder} holds no image files ({', '.join(IMAGE_SUFFIXES)})")
    return files


def load_set(which: str) -> list[np.ndarray]:
    """The textures of a set: 'train', 'test', 'low_texture', or a folder of image files."""
    if which in SETS:
        return [bundled(n) for n in SETS[which]]
    return [read_image(p) for p in _image_files(Path(which))]
