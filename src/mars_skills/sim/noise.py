"""Sensors as they are: depth noise and holes, colour noise, camera miscalibration, and fixtures
that are not quite where the map says. `SensorNoise` is the spec, `NOISE_PRESETS` the named ones.

Figures of the `realsense` preset (an Intel RealSense D435-class active stereo camera at
0.3-2 m) and where they come from:

- depth: Gaussian along the optical axis with σ(z) = a + b·z², a = 0.5 mm, b = 2 mm/m², so
  σ = 1.0 mm at 0.5 m, 2.5 mm at 1 m, 5.0 mm at 1.5 m. Stereo depth error grows with z²: Intel's
  RMS model `z² · subpixel / (f_px · baseline)` (Grunnet-Jepsen et al., "Tuning depth cameras
  for best performance", Intel white paper, 2018; Keselman et al., "Intel RealSense
  stereoscopic depth cameras", CVPR workshops 2017) gives 2.5 mm at 1 m for a D435
  (f ≈ 640 px, baseline 50 mm, subpixel 0.08), and Ahn et al., "Analysis and noise modeling of
  the Intel RealSense D435 for mobile robots" (UR 2019) fit a quadratic to the measured axial
  noise. The datasheet bound (D400 series: RMS error ≤ 2 % at 2 m) is far above this fit.
- holes: the farther pixel of any 4-neighbour pair whose inverse depths differ by more than
  0.02 /m (a 2 cm step at 1 m, 4.5 cm at 1.5 m) and whose depths by more than 1 cm (so that a
  wrist camera at 10 cm does not see every slope as an edge) is invalid with probability 0.6
  — the occlusion shadow that stereo leaves beside a foreground edge, whose width in pixels is
  f·baseline·Δ(1/z), about one pixel at these image sizes — and any pixel with probability
  0.002 (texture-poor or specular spots). The test is on inverse depth (disparity), as stereo
  matching is, so a plane, even a far floor seen at a grazing angle, has no edges. Our choice
  of figures, matching the look of D435 frames, not a published fit.
- colour: Gaussian per channel, σ = 3 levels of 255, rounded and clipped (a consumer RGB sensor
  in indoor light; our choice).
- extrinsic calibration: per camera and seed, translation N(0, 2 mm) per axis, its length
  clipped to 5 mm, and a turn about a random axis of |N(0, 0.5°)| clipped to 1°: the residual
  of a checkerboard or hand-eye calibration done with care (our choice, a few mm and under 1°).
- fixtures: per seed, every top-level fixture and every free object's initial pose shifted
  together by a uniform ±2 cm in x and y and turned by a uniform ±1° about the vertical through
  the mean of the fixtures' origins: the lab is not exactly where its map says.

Invalid depth is NaN (`mars_skills.observation.CameraFrame`). Everything random is drawn from
generators made from the reset seed (`noise_rng`), so the same seed gives the same frames.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from mars_skills.errors import MarsError, UnknownNameError

# first word of every noise generator's seed: keeps noise draws apart from the reset's own
_NOISE_SALT = 0x5E45


@dataclass(frozen=True)
class SensorNoise:
    """How far the sensors and the map are from the truth. All zeros: exact (`is_exact`).

    depth σ(z) = depth_sigma_m + depth_sigma_per_m2 · z² (m, z in m); a 4-neighbour pair whose
    inverse depths differ by more than edge_jump_per_m (1/m; 0.02: 2 cm at 1 m) and depths by
    more than edge_min_step_m (m) makes its farther pixel an edge pixel; edge_hole_prob,
    dropout_prob: chance that an edge pixel / any pixel reads NaN; rgb_sigma: colour noise in
    levels of 255; calibration_*: the error of each camera's extrinsics (translation σ per axis
    and clip of its length in m, rotation σ and clip in degrees); fixture_shift_m,
    fixture_yaw_deg: half-widths of the uniform shift (x and y) and turn of the fixtures.
    """

    name: str
    depth_sigma_m: float = 0.0
    depth_sigma_per_m2: float = 0.0
    edge_jump_per_m: float = 0.02
    edge_min_step_m: float = 0.01
    edge_hole_prob: float = 0.0
    dropout_prob: float = 0.0
    rgb_sigma: float = 0.0
    calibration_sigma_m: float = 0.0
    calibration_max_m: float = 0.0
    calibration_sigma_deg: float = 0.0
    calibration_max_deg: float = 0.0
    fixture_shift_m: float = 0.0
    fixture_yaw_deg: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name != "name" and not (math.isfinite(value) and value >= 0.0):
                raise MarsError(f"sensor noise {self.name!r}: {f.name} must be ≥ 0, got {value}")
        for p in ("edge_hole_prob", "dropout_prob"):
            if getattr(self, p) > 1.0:
                raise MarsError(f"sensor noise {self.name!r}: {p} is a probability, 0 to 1")

    @property
    def is_exact(self) -> bool:
        """True when nothing is perturbed: frames and poses are bit-identical to no noise."""
        return self.images_exact and not (
            self.calibration_sigma_m or self.calibration_sigma_deg or self.moves_fixtures
        )

    @property
    def images_exact(self) -> bool:
        """True when rendered pixels are returned untouched."""
        return not (
            self.depth_sigma_m
            or self.depth_sigma_per_m2
            or self.edge_hole_prob
            or self.dropout_prob
            or self.rgb_sigma
        )

    @property
    def moves_fixtures(self) -> bool:
        """True when fixtures are moved per seed."""
        return bool(self.fixture_shift_m or self.fixture_yaw_deg)

    def depth_sigma_at(self, depth_m: np.ndarray | float) -> np.ndarray:
        """σ (m) of the depth noise at depth `depth_m` (m), any shape."""
        z = np.asarray(depth_m, dtype=float)
        return self.depth_sigma_m + self.depth_sigma_per_m2 * z * z

    def with_overrides(self, overrides: Mapping[str, float]) -> SensorNoise:
        """This spec with some numeric fields replaced (names as the fields')."""
        known = {f.name for f in fields(self)} - {"name"}
        for key in overrides:
            if key not in known:
                raise UnknownNameError("sensor noise field", key, known)
        values: dict[str, Any] = dict(overrides)
        return replace(self, **values) if values else self


NONE = SensorNoise(name="none")
REALSENSE = SensorNoise(
    name="realsense",
    depth_sigma_m=0.0005,
    depth_sigma_per_m2=0.002,
    edge_jump_per_m=0.02,
    edge_min_step_m=0.01,
    edge_hole_prob=0.6,
    dropout_prob=0.002,
    rgb_sigma=3.0,
    calibration_sigma_m=0.002,
    calibration_max_m=0.005,
    calibration_sigma_deg=0.5,
    calibration_max_deg=1.0,
    fixture_shift_m=0.02,
    fixture_yaw_deg=1.0,
)
NOISE_PRESETS: dict[str, SensorNoise] = {n.name: n for n in (NONE, REALSENSE)}


def noise_preset(name: str) -> SensorNoise:
    """The preset called `name`; UnknownNameError listing the valid names otherwise."""
    if name not in NOISE_PRESETS:
        raise UnknownNameError("noise preset", name, NOISE_PRESETS)
    return NOISE_PRESETS[name]


def resolve_noise(
    choice: str | SensorNoise | None,
    scene_choice: str = "none",
    scene_overrides: Mapping[str, float] | None = None,
) -> SensorNoise:
    """The noise to run with: a SensorNoise as given; a preset name (the caller's choice, e.g.
    `--noise`), or with None the scene file's `scene_choice`, refined by the scene's overrides —
    except `none`, which is always exact."""
    if isinstance(choice, SensorNoise):
        return choice
    spec = noise_preset(scene_choice if choice is None else choice)
    if spec.name == NONE.name:
        return spec
    return spec.with_overrides(scene_overrides or {})


def noise_rng(seed: int, *stream: int) -> np.random.Generator:
    """A generator for one stream of noise draws of reset `seed` (`stream`: small ints naming
    what it is for), independent of the reset's own draws and of every other stream."""
    return np.random.default_rng([_NOISE_SALT, seed, *stream])


# --------------------------------------------------------------------------- images


def depth_edges(depth_m: np.ndarray, jump_per_m: float, min_step_m: float = 0.0) -> np.ndarray:
    """(H, W) bool: the farther pixel of every 4-neighbour pair of `depth_m` (H, W, m) whose
    inverse depths differ by more than `jump_per_m` (1/m) and depths by more than `min_step_m`
    (m); pairs with a NaN are no edge."""
    z = np.asarray(depth_m, dtype=np.float64)
    far = np.zeros(z.shape, dtype=bool)
    with np.errstate(invalid="ignore", divide="ignore"):
        inv = 1.0 / z
        for axis in (0, 1):
            # the second pixel of a pair is the farther one where both steps exceed the bounds
            d_inv = -np.diff(inv, axis=axis)
            d_z = np.diff(z, axis=axis)
            second_far = (d_inv > jump_per_m) & (d_z > min_step_m)
            first_far = (-d_inv > jump_per_m) & (-d_z > min_step_m)
            if axis == 0:
                far[1:, :] |= second_far
                far[:-1, :] |= first_far
            else:
                far[:, 1:] |= second_far
                far[:, :-1] |= first_far
    return far


def noisy_depth(depth_m: np.ndarray, noise: SensorNoise, rng: np.random.Generator) -> np.ndarray:
    """A copy of `depth_m` (H, W) float32 (m, NaN = no return) with axial Gaussian noise of
    σ(z), edge holes and random dropouts (NaN). Draws from `rng` in a fixed order."""
    clean = np.asarray(depth_m, dtype=np.float32)
    sigma = noise.depth_sigma_at(np.nan_to_num(clean, nan=0.0))
    out = (clean + rng.standard_normal(clean.shape) * sigma).astype(np.float32)
    edges = depth_edges(clean, noise.edge_jump_per_m, noise.edge_min_step_m)
    holes = edges & (rng.random(clean.shape) < noise.edge_hole_prob)
    holes |= rng.random(clean.shape) < noise.dropout_prob
    out[holes] = np.nan
    return out


def noisy_rgb(rgb: np.ndarray, noise: SensorNoise, rng: np.random.Generator) -> np.ndarray:
    """A copy of `rgb` (H, W, 3) uint8 with Gaussian noise of `rgb_sigma` levels per channel,
    rounded and clipped to 0..255."""
    if not noise.rgb_sigma or rgb.size == 0:
        return rgb
    noisy = rgb.astype(np.float32) + rng.standard_normal(rgb.shape, dtype=np.float32) * np.float32(
        noise.rgb_sigma
    )
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)


# --------------------------------------------------------------------------- poses


@dataclass(frozen=True)
class PoseError:
    """A small rigid error: dp_m (3,) translation, R (3, 3) rotation (its angle in `angle_deg`)."""

    dp_m: np.ndarray
    R: np.ndarray

    @property
    def angle_deg(self) -> float:
        return float(np.degrees(np.linalg.norm(Rotation.from_matrix(self.R).as_rotvec())))


def draw_calibration_error(noise: SensorNoise, rng: np.random.Generator) -> PoseError:
    """One camera's extrinsic error: translation N(0, σ) per axis with its length clipped to
    `calibration_max_m`, rotation |N(0, σ_deg)| clipped to `calibration_max_deg` about a
    uniformly random axis."""
    dp = rng.normal(0.0, noise.calibration_sigma_m, 3)
    length = float(np.linalg.norm(dp))
    if length > noise.calibration_max_m:
        dp *= noise.calibration_max_m / length
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angle_deg = min(abs(rng.normal(0.0, noise.calibration_sigma_deg)), noise.calibration_max_deg)
    R = Rotation.from_rotvec(axis * math.radians(angle_deg)).as_matrix()
    return PoseError(dp, R)


@dataclass(frozen=True)
class FixtureShift:
    """The per-seed rigid move of the fixtures: p' = pivot + Rz(dyaw) (p - pivot) + (dx, dy, 0);
    pivot_m (3,) on the vertical turned about."""

    dx_m: float
    dy_m: float
    dyaw_deg: float
    pivot_m: np.ndarray

    def apply(self, p_world_m: np.ndarray) -> np.ndarray:
        """The moved point (3,) m."""
        c, s = math.cos(math.radians(self.dyaw_deg)), math.sin(math.radians(self.dyaw_deg))
        r = np.asarray(p_world_m, dtype=float) - self.pivot_m
        return self.pivot_m + np.array(
            [c * r[0] - s * r[1] + self.dx_m, s * r[0] + c * r[1] + self.dy_m, r[2]]
        )

    def bound_m(self, p_world_m: np.ndarray, noise: SensorNoise) -> float:
        """The most that any draw of `noise` can move point `p_world_m` (m)."""
        r = float(np.linalg.norm((np.asarray(p_world_m, dtype=float) - self.pivot_m)[:2]))
        turn = 2.0 * r * math.sin(math.radians(noise.fixture_yaw_deg) / 2.0)
        return math.hypot(noise.fixture_shift_m, noise.fixture_shift_m) + turn


def draw_fixture_shift(
    noise: SensorNoise, rng: np.random.Generator, pivot_m: np.ndarray
) -> FixtureShift:
    """Uniform ±`fixture_shift_m` in x and y, ±`fixture_yaw_deg` about the vertical at `pivot_m`."""
    a, y = noise.fixture_shift_m, noise.fixture_yaw_deg
    return FixtureShift(
        float(rng.uniform(-a, a)),
        float(rng.uniform(-a, a)),
        float(rng.uniform(-y, y)),
        np.asarray(pivot_m, dtype=float),
    )
