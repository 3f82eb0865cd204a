"""The anchor of the speed benchmarks: the paper's two-scale iteration as a first NumPy port writes it.

    python benchmarks/naive_port.py [--iterations 300]
    python benchmarks/naive_port.py --against default --against paper [--rounds 12]

The second form measures the ratio of the issue's target: ``pursuit train``'s iteration
(a bundled preset, or ``default``; two threads) against the port, in turns within one
process, the order alternating, and prints the median and quartiles of the paired ratios
(a shared host's drift moves both sides of a pair alike).

What a researcher porting the MATLAB code writes first, and the yardstick that the
project's speed is measured against, in the same run, on the same host
(``benchmarks/time_to_accuracy.py`` prints the ratio):

* the world: a textured plane seen through a pan-tilt pinhole camera, the
  central 96 x 96 window rendered by bilinear sampling (``scipy.ndimage``), the
  object's velocity redrawn every 20 iterations and reversed every 10, a new
  texture every 200, the eye re-centred past 25 / 15 deg;
* two scales (the coarse one: 96 px reduced twice by ``cv2.pyrDown``, 8 x 8
  patches at stride 2; the fine one: 72 px, stride 8), each patch pair normalised;
* matching pursuit vectorised over the patches, with fresh correlations
  ``R D^T`` at each of its 10 steps (no Gram matrix);
* the gradient step on the bases (eq. 3) and their renormalisation;
* the natural actor-critic of one softmax policy per axis over 9 actions
  (Bhatnagar et al. 2009), features z-scored online, reward ``-(e_C + e_F)``.

It is not the project's model (no delay of the transition, no plug-ins, no
checks), and nothing of ``pursuit`` runs in its iteration: it is a
cost to compare with, not a result. Only the bundled textures are read from the
package.
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np
from scipy.ndimage import map_coordinates

PAN_ACTIONS = np.array([-32.0, -16.0, -8.0, -4.0, 0.0, 4.0, 8.0, 16.0, 32.0])
TILT_ACTIONS = np.array([-24.0, -16.0, -8.0, -4.0, 0.0, 4.0, 8.0, 16.0, 24.0])
SCALES = ((96, 2, 2), (72, 0, 8))              # (window, pyramid reductions, stride)
N_BASES, N_COEF, PATCH, ETA = 288, 10, 8, 0.5
GAMMA, XI_J, ALPHA_V, ALPHA_N, ALPHA_P, DECAY = 0.3, 0.01, 0.4, 0.4, 0.4, 0.01
FOCAL, DT, SIDE = 257.0, 0.1, 96


def rotation(pan: float, tilt: float) -> np.ndarray:
    p, t = np.radians(pan), np.radians(tilt)
    r_pan = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    r_tilt = np.array([[1, 0, 0], [0, np.cos(t), np.sin(t)], [0, -np.sin(t), np.cos(t)]])
    return r_tilt @ r_pan


class NaivePort:
    """One training run of the paper's two-scale model, written the first way."""

    def __init__(self, textures: list[np.ndarray], seed: int = 0):
        self.rng = rng = np.random.default_rng(seed)
        self.textures = textures
        c = np.arange(SIDE) + 0.5 - SIDE / 2
        u, v = np.meshgrid(c / FOCAL, -c / FOCAL)
        self.rays = np.stack([u.ravel(), v.ravel(), np.ones(u.size)])        # camera rays of the window
        self.D = []
        for _ in SCALES:
            D = rng.random((N_BASES, 2 * PATCH * PATCH)) - 0.5
            self.D.append(D / np.linalg.norm(D, axis=1, keepdims=True))
        n_features = N_BASES * len(SCALES)
        self.W = [rng.uniform(-0.4, 0.4, (9, n_features)) for _ in range(2)]    # actor, per axis
        self.w = [np.zeros((9, n_features)) for _ in range(2)]                  # natural gradient
        self.v = rng.uniform(-0.05, 0.05, n_features)                           # critic
        self.J, self.mean, self.var = 0.0, np.zeros(n_features), np.ones(n_features)
        self.eye, self.eye_v = np.zeros(2), np.zeros(2)
        self.obj, self.obj_v = np.zeros(2), np.zeros(2)
        self.k, self.previous, self.last = 0, None, None
        self.texture = textures[0]

    def render(self) -> np.ndarray:
        """The central window: each ray turned by the eye, met with the plane, sampled bilinearly."""
        d = rotation(*self.eye) @ self.rays
        x, y = d[0] / d[2] - np.tan(np.radians(self.obj[0])), d[1] / d[2] - np.tan(np.radians(self.obj[1]))
        h, w = self.texture.shape
        col, row = (x / 2.0 + 0.5) * w, (0.5 - y * w / (2.0 * h)) * h
        img = map_coordinates(self.texture, [row, col], order=1, cval=0.5)
        return img.reshape(SIDE, SIDE)

    def patches(self, frame: np.ndarray) -> list[np.ndarray]:
        out = []
        for window, levels, stride in SCALES:
            r0 = (SIDE - window) // 2
            img = frame[r0:r0 + window, r0:r0 + window].astype(np.float32)
            for _ in range(levels):
                img = cv2.pyrDown(img)
            p = np.lib.stride_tricks.sliding_window_view(img, (PATCH, PATCH))[::stride, ::stride]
            out.append(p.reshape(-1, PATCH * PATCH).astype(np.float64))
        return out

    def code(self, X: np.ndarray, s: int) -> tuple[np.ndarray, float]:
        """Matching pursuit (fresh correlations at each step), eq. (4)'s features, eq. (3)'s error and step."""
        X = X - X.mean(axis=1, keepdims=True)
        X /= np.maximum(np.linalg.norm(X, axis=1, keepdims=True), 1e-8)
        D, rows = self.D[s], np.arange(X.shape[0])
        R, coef = X.copy(), np.zeros((X.shape[0], N_BASES))
        for _ in range(N_COEF):
            C = R @ D.T
            k = np.argmax(np.abs(C), axis=1)
            a = C[rows, k]
            coef[rows, k] += a
            R -= a[:, None] * D[k]
        error = np.sum(R * R) / max(np.sum(X * X), 1e-12)
        D = D + ETA / X.shape[0] * coef.T @ R
        self.D[s] = D / np.linalg.norm(D, axis=1, keepdims=True)
        return np.mean(coef ** 2, axis=0), error

    def world(self, command: np.ndarray) -> None:
        """The eye and the object move over dt; the schedule of the paper's training."""
        self.eye += self.eye_v * DT
        self.obj += self.obj_v * DT
        for axis, limit in enumerate((25.0, 15.0)):
            if abs(self.eye[axis]) >= limit:
                self.eye[axis] = 0.0
        self.eye_v = np.clip(command, [-30.0, -20.0], [30.0, 20.0])
        self.k += 1
        if self.k % 200 == 0:
            self.texture = self.textures[self.rng.integers(len(self.textures))]
            self.obj = self.eye.copy()
        if self.k % 20 == 0:
            self.obj_v = self.rng.uniform([-25.0, -15.0], [25.0, 15.0])
        elif self.k % 10 == 0:
            self.obj_v = -self.obj_v

    def step(self) -> None:
        current = self.patches(self.render())
        if self.previous is None:
            self.previous = current
            self.world(self.eye_v)
            return
        coded = [self.code(np.concatenate([p, c], axis=1), s)
                 for s, (p, c) in enumerate(zip(self.previous, current))]
        self.previous = current
        f = np.concatenate([c[0] for c in coded])
        reward = -sum(c[1] for c in coded)
        self.mean += 0.01 * (f - self.mean)
        self.var += 0.01 * ((f - self.mean) ** 2 - self.var)
        x = (f - self.mean) / np.sqrt(self.var + 1e-12) / np.sqrt(f.size)
        if self.last is not None:                       # the natural actor-critic on (x, a, r, x')
            x0, actions, pis = self.last
            self.J += XI_J * (reward - self.J)
            delta = reward - self.J + GAMMA * self.v @ x - self.v @ x0
            self.v += ALPHA_V * delta * x0
            for axis in range(2):
                psi = np.outer(np.eye(9)[actions[axis]] - pis[axis], x0)
                w = self.w[axis]
                w += ALPHA_N * (delta * psi - psi * np.sum(psi * w))
                self.W[axis] = self.W[axis] * (1 - ALPHA_P * DECAY) + ALPHA_P * w
        actions, pis, change = [], [], np.zeros(2)
        for axis, table in enumerate((PAN_ACTIONS, TILT_ACTIONS)):
            z = self.W[axis] @ x
            pi = np.exp(z - z.max())
            pi /= pi.sum()
            a = int(self.rng.choice(9, p=pi))
            actions.append(a)
            pis.append(pi)
            change[axis] = table[a]
        self.last = (x, actions, pis)
        self.world(self.eye_v + change)


def timed(step, iterations: int, warmup: int) -> float:
    """Calls per second of ``step`` over ``iterations`` calls, after ``warmup`` untimed ones."""
    for _ in range(warmup):
        step()
    t0 = time.perf_counter()
    for _ in range(iterations):
        step()
    return iterations / (time.perf_counter() - t0)


def rate(port: NaivePort, iterations: int, warmup: int = 20) -> float:
    """Iterations per second of the port's training iteration."""
    return timed(port.step, iterations, warmup)


def paired(against: list[str], rounds: int, iterations: int) -> dict[str, list[float]]:
    """Per configuration of ``against`` (``default`` or a bundled preset), the ratios of its
    training iteration's rate (two threads) to the port's, one per round of turns; the turns'
    order alternates. Each turn steps a few iterations first, to refill the caches."""
    from pursuit.config import Config
    from pursuit.textures import load_set
    from pursuit.training import Trainer

    textures = load_set("train")
    port = NaivePort(textures)
    runs = {name: Trainer((Config() if name == "default" else Config.from_toml(name)).override(["training.threads=2"]),
                          textures) for name in against}

    for t in runs.values():
        timed(t.step, 200, 10)
    timed(port.step, 20, 10)
    ratios: dict[str, list[float]] = {name: [] for name in runs}
    for r in range(rounds):
        order = ["naive", *runs] if r % 2 == 0 else [*list(runs)[::-1], "naive"]
        rates = {name: timed(port.step, iterations, 10) if name == "naive" else timed(runs[name].step, 4 * iterations, 10)
                 for name in order}
        for name in runs:
            ratios[name].append(rates[name] / rates["naive"])
    return ratios


def main() -> None:
    from pursuit.engine.timing import single_threaded_libraries
    from pursuit.textures import load_set

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--iterations", type=int, default=300, help="the port's iterations per turn (the others: 4x)")
    p.add_argument("--against", action="append", default=[], metavar="CONFIG",
                   help="default or a bundled preset (paper): its it/s as a multiple of the port's, paired")
    p.add_argument("--rounds", type=int, default=12)
    args = p.parse_args()
    with single_threaded_libraries():
        if not args.against:
            r = rate(NaivePort(load_set("train")), args.iterations)
            print(f"naive NumPy port of the paper's two-scale iteration: {r:.0f} it/s (one thread)")
            return
        ratios = paired(args.against, args.rounds, args.iterations)
    for name, rs in ratios.items():
        q = np.percentile(rs, [25, 50, 75])
        print(f"{name}: {q[1]:.2f}x the naive port (quartiles of {len(rs)} paired turns {q[0]:.2f}-{q[2]:.2f})")


if __name__ == "__main__":
    main()
