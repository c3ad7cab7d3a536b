"""RealSense-like sensor noise applied to exact rendered frames, every part seeded.

Depth (after Intel's D400 datasheet and "Tuning depth cameras for best performance"): the RMS
depth error of active stereo grows with the square of the distance,
sigma_z = k z^2 with k = subpixel / (focal_px * baseline): 0.08 / (600 px * 55 mm) = 0.0024 /m
for a D415, 0.08 / (500 px * 18 mm) = 0.009 /m for a short-range D405; independent from pixel
to pixel here. Stereo matching fails at
silhouette edges, on grazing surfaces and here and there at random: those pixels read 0.
At depth edges some pixels are "flying": they read a depth between the near and the far side.

Colour: slight optical blur, a per-frame exposure gain, and shot noise whose variance grows
linearly with the signal (sigma^2 = gain * I + read^2, Gaussian approximation of Poisson
statistics). Optional per-frame jitter shifts both images by a small random sub-pixel offset
(vibration of the mount).

Gaussian and uniform noise come from banks of samples drawn once per seed; each frame reads
them at random offsets. That is ~10x cheaper than drawing 900 k fresh samples per frame and
keeps pixels and frames independent unless two offsets coincide.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from pipeline.config.keys import default

__all__ = ["NoiseModel"]

_BANK = 1 << 22  # standard normal samples per bank (16 MiB of float32)


@lru_cache(maxsize=4)
def _banks(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A bank of standard normal and one of uniform [0, 1) samples, float32, read-only."""
    rng = np.random.default_rng([seed, 0x5EED])
    normal, uniform = (
        rng.standard_normal(_BANK, dtype=np.float32),
        rng.random(_BANK, dtype=np.float32),
    )
    normal.setflags(write=False)
    uniform.setflags(write=False)
    return normal, uniform


def _draw(
    rng: np.random.Generator, bank: np.ndarray, shape: tuple[int, ...], normal: bool
) -> np.ndarray:
    """Samples of ``shape`` read from ``bank`` at a random offset (fresh ones if it is too small)."""
    n = int(np.prod(shape))
    if n > bank.shape[0]:
        return (
            rng.standard_normal(shape, dtype=np.float32)
            if normal
            else rng.random(shape, dtype=np.float32)
        )
    start = int(rng.integers(0, bank.shape[0] - n + 1))
    return bank[start : start + n].reshape(shape)


@dataclass(frozen=True)
class NoiseModel:
    """Parameters of the sensor noise; ``enabled = False`` gives exact frames.

    Attributes:
        enabled: Apply any noise at all.
        depth_k: Depth noise coefficient k in sigma_z = k z^2 [1/m].
        invalid_random: Probability that any pixel reads 0.
        invalid_edge: Probability that a pixel at a depth edge reads 0.
        flying: Probability that a (still valid) pixel at a depth edge reads a depth between
            the near and far sides.
        edge_threshold: Depth jump within a 3x3 neighbourhood that makes an edge [m].
        grazing_deg: Surfaces seen more obliquely than this angle from their normal read 0 [deg].
        blur_sigma: Gaussian blur of the colour image [px]; 0 for none.
        exposure_sigma: Relative standard deviation of the per-frame exposure gain.
        shot_gain: Shot-noise variance per unit of signal [DN].
        read_noise: Signal-independent colour noise [DN].
        jitter_px: Standard deviation of the per-frame image shift [px]; 0 for none.
    """

    enabled: bool = default("cameras.noise", "enabled")
    depth_k: float = default("cameras.noise", "depth_k")
    invalid_random: float = default("cameras.noise", "invalid_random")
    invalid_edge: float = default("cameras.noise", "invalid_edge")
    flying: float = default("cameras.noise", "flying")
    edge_threshold: float = default("cameras.noise", "edge_threshold")
    grazing_deg: float = default("cameras.noise", "grazing_deg")
    blur_sigma: float = default("cameras.noise", "blur_sigma")
    exposure_sigma: float = default("cameras.noise", "exposure_sigma")
    shot_gain: float = default("cameras.noise", "shot_gain")
    read_noise: float = default("cameras.noise", "read_noise")
    jitter_px: float = default("cameras.noise", "jitter_px")

    def __post_init__(self) -> None:
        for name in ("invalid_random", "invalid_edge", "flying"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(
                    f"noise.{name} is a probability in [0, 1], got {getattr(self, name)}"
                )
        for name in (
            "depth_k",
            "edge_threshold",
            "blur_sigma",
            "exposure_sigma",
            "shot_gain",
            "read_noise",
            "jitter_px",
        ):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"noise.{name} must be >= 0, got {getattr(self, name)}")
        if not 0.0 < self.grazing_deg <= 90.0:
            raise ValueError(f"noise.grazing_deg must lie in (0, 90], got {self.grazing_deg}")

    def depth_sigma(self, z: np.ndarray | float) -> np.ndarray | float:
        """Standard deviation of the depth noise [m] at depth z [m]."""
        return self.depth_k * np.square(z)

    def apply(
        self,
        color: np.ndarray,
        depth: np.ndarray,
        cos_incidence: np.ndarray,
        rng: np.random.Generator,
        bank_seed: int,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Degrade an exact frame; the inputs may be overwritten.

        Args:
            color: RGB [DN], uint8, shape (H, W, 3).
            depth: Camera depth [m], float32, shape (H, W); 0 where there is no surface.
            cos_incidence: |cos| of the angle between ray and surface normal, shape (H, W).
            rng: This frame's generator.
            bank_seed: Seed of the shared sample banks.

        Returns:
            The colour, uint8 (H, W, 3), and the depth [m], float32 (H, W), 0 = invalid.
        """
        if not self.enabled:
            return color, depth
        normal, uniform = _banks(bank_seed)
        h, w = depth.shape
        if self.jitter_px > 0:
            shift = np.float32([[1, 0, 0], [0, 1, 0]])
            shift[:, 2] = rng.normal(0.0, self.jitter_px, 2)
            keep = {"dsize": (w, h), "borderMode": cv2.BORDER_REPLICATE}
            color = cv2.warpAffine(color, shift, flags=cv2.INTER_LINEAR, **keep)
            depth = cv2.warpAffine(depth, shift, flags=cv2.INTER_NEAREST, **keep)
            cos_incidence = cv2.warpAffine(cos_incidence, shift, flags=cv2.INTER_NEAREST, **keep)
        # depth: edges from the 3x3 min/max, then z^2 noise, flying and invalid pixels
        near, far = cv2.erode(depth, None), cv2.dilate(depth, None)
        edge = (far - near) > self.edge_threshold
        sigma = cv2.multiply(depth, depth, scale=self.depth_k)
        noisy = cv2.add(depth, cv2.multiply(_draw(rng, normal, (h, w), True), sigma, dst=sigma))
        u = _draw(rng, uniform, (h, w), False)
        flying = edge & (u < self.flying)
        if flying.any():
            mix = rng.random(int(flying.sum()), dtype=np.float32)
            noisy[flying] = near[flying] + mix * (far[flying] - near[flying])
        drop_edge = self.flying + self.invalid_edge * (1.0 - self.flying)
        invalid = (cos_incidence < np.cos(np.radians(self.grazing_deg))) | (
            u > 1.0 - self.invalid_random
        )
        invalid |= edge & (u >= self.flying) & (u < drop_edge)
        invalid |= depth <= 0
        noisy[invalid] = 0.0
        # colour: blur and exposure gain g in one pass, then shot and read noise N sqrt(shot I + read^2)
        gain = 1.0 + self.exposure_sigma * float(rng.standard_normal())
        if self.blur_sigma > 0:
            kernel = cv2.getGaussianKernel(
                2 * int(np.ceil(2.0 * self.blur_sigma)) + 1, self.blur_sigma
            )
            color = cv2.sepFilter2D(
                color, -1, kernel * gain, kernel, borderType=cv2.BORDER_REPLICATE
            )
        else:
            color = cv2.multiply(color, gain)
        spread = cv2.LUT(color, self._shot_sigma())  # float32, (H, W, 3)
        cv2.multiply(_draw(rng, normal, color.shape, True), spread, dst=spread)
        return cv2.add(color, spread, dtype=cv2.CV_8U), noisy  # rounds and saturates

    def _shot_sigma(self) -> np.ndarray:
        """Colour noise standard deviation [DN] for each 8-bit signal level, shape (256,)."""
        return np.sqrt(self.shot_gain * np.arange(256) + self.read_noise**2).astype(np.float32)
