import os

import numpy as np
import pytest

from pursuit.config import Config

os.environ.setdefault("MUJOCO_GL", "osmesa")   # before mujoco is first imported (pursuit.worlds.icub's default)


@pytest.fixture
def small_cfg():
    """A quick configuration of the paper's model: small dictionaries, short intervals."""
    cfg = Config.from_toml("paper")
    return cfg.override(["coding.coarse.n_bases=32", "coding.fine.n_bases=32",
                         "training.metrics_every=50", "training.checkpoint_every=100",
                         "training.mae_window=20"])


@pytest.fixture
def texture():
    rng = np.random.default_rng(0)
    from scipy.ndimage import gaussian_filter

    return np.clip(gaussian_filter(rng.random((512, 512)), 1.0) * 3 - 1.0, 0, 1).astype(np.float32)


@pytest.fixture
def texture_folder(tmp_path):
    """A folder of two small smooth-noise photographs (PNG), for world.textures."""
    import cv2
    from scipy.ndimage import gaussian_filter

    folder = tmp_path / "tex"
    folder.mkdir()
    rng = np.random.default_rng(2)
    for i in range(2):
        img = gaussian_filter(rng.random((200, 200)), 1.5)
        cv2.imwrite(str(folder / f"t{i}.png"), ((img - img.min()) / np.ptp(img) * 255).astype(np.uint8))
    return folder
