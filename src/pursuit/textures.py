"""Natural-photograph textures for the moving plane.

The paper draws 20 training textures and a disjoint test set from the
TESTIMAGES collection of natural photographs, which needs a download. We use
the photographs that ship inside the scikit-image wheel (and one inside
matplotlib's), so that a fresh install trains with no network. The split is
fixed:

* ``TEST`` (5): natural photographs of everyday scenes, like the paper's
  TESTIMAGES test set; held out, used only by the test protocol (§5).
* ``TRAIN`` (13): every other bundled photograph: scenes, surface textures
  (brick, grass, gravel), documents, astronomy, microscopy, a retinal fundus.
  Variety here helps the bases generalise (paper §3.1).

Left out: ``clock`` (skimage's deliberately motion-blurred photograph: the blur
removes the horizontal texture that pan pursuit needs) and the synthetic images.
The stereo pair ``motorcycle_left``/``motorcycle_right`` contributes one view.
A folder of the user's own images may replace either set.

Every texture is greyscale ``float32`` in [0, 1].
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

TRAIN: tuple[str, ...] = (
    "astronaut", "brick", "camera", "cell", "coins", "grass", "gravel", "hubble_deep_field",
    "immunohistochemistry", "moon", "page", "retina", "text",
)
TEST: tuple[str, ...] = ("chelsea", "coffee", "grace_hopper", "motorcycle_left", "rocket")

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


def set_names(which: str) -> list[str]:
    """The names of a set's textures, in :func:`load_set`'s order (file names for a folder)."""
    if which == "train":
        return list(TRAIN)
    if which == "test":
        return list(TEST)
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
    """The textures of a set: 'train', 'test', or a folder of image files."""
    if which == "train":
        return [bundled(n) for n in TRAIN]
    if which == "test":
        return [bundled(n) for n in TEST]
    return [read_image(p) for p in _image_files(Path(which))]
