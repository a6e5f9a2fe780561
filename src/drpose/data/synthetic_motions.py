"""The synthetic people's motions: the generator config, one model of joint-angle curves per motion (Walk, Jog,
Wave, Squat, Turn, Reach), per-person bone lengths, and whole clips in world coordinates (metres, z up, floor
at z = 0, the root within ``volume_radius`` of the capture-volume centre)."""

from __future__ import annotations

import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d

from drpose.data.synthetic_body import (
    ANGLE_NAMES,
    ANKLE_HEIGHT_M,
    BONE_LENGTHS_M,
    MIRROR_BONE,
    clip_to_limits,
    forward_kinematics,
)

MOTIONS = ("Walk", "Jog", "Wave", "Squat", "Turn", "Reach")


@dataclass(frozen=True)
class SyntheticConfig:
    """Everything the generated 3D depends on (hashed by :class:`SyntheticDataModule` for its cache)."""

    fps: float = 50.0
    frames_per_clip: int = 50
    motions: tuple[str, ...] = MOTIONS
    height_std: float = 0.05  # per-subject overall scale, relative std
    bone_std: float = 0.03  # per-subject, per-bone relative std (left/right alike)
    angle_noise_deg: float = 3.0  # std of the smoothed noise added to every joint angle
    angle_noise_smooth_s: float = 0.15  # Gaussian smoothing of that noise, seconds
    volume_center: tuple[float, float] = (0.0, 0.0)  # world x, y of the capture-volume centre, metres
    volume_radius: float = 1.5  # the root stays within this distance of the centre, metres

    def __post_init__(self) -> None:
        unknown = [m for m in self.motions if m not in MOTION_MODELS]
        if unknown or not self.motions:
            raise ValueError(f"SyntheticConfig.motions: unknown {unknown}; choose from {list(MOTION_MODELS)}")
        if self.frames_per_clip < 2 or self.fps <= 0:
            raise ValueError(
                f"SyntheticConfig: need frames_per_clip >= 2 and fps > 0, "
                f"found {self.frames_per_clip} and {self.fps}"
            )


@dataclass
class _Clip:
    """Angle curves (degrees, (N,) each) plus the root path of one clip."""

    angles: dict[str, np.ndarray]
    heading: np.ndarray  # (N,) degrees, yaw of the body's forward axis from world x
    path_xy: np.ndarray | None = None  # (N, 2) root path; None = feet planted at a random spot
    bounce: np.ndarray | None = None  # (N,) extra root height, metres (flight phase of a jog)


# --- motion models: each returns a _Clip of angle curves (degrees) for times t (seconds) -------------

def _rest(n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """A relaxed standing posture with a little per-clip variation."""
    base = {
        "pelvis_pitch": rng.uniform(-2, 4), "pelvis_roll": 0.0, "spine_bend": rng.uniform(0, 5),
        "spine_lat": 0.0, "spine_twist": 0.0, "head_pitch": rng.uniform(-5, 12),
        "head_yaw": rng.uniform(-20, 20),
    }
    for s in "lr":
        base |= {
            f"hip_flex_{s}": rng.uniform(0, 6), f"hip_abd_{s}": rng.uniform(2, 8),
            f"knee_{s}": rng.uniform(2, 8),
            f"shoulder_flex_{s}": rng.uniform(-5, 10), f"shoulder_abd_{s}": rng.uniform(5, 15),
            f"shoulder_rot_{s}": rng.uniform(-10, 20), f"elbow_{s}": rng.uniform(8, 25),
        }
    return {k: np.full(n, float(v)) for k, v in base.items()}


def _circle_path(
    t: np.ndarray, speed: float, radius: float, rng: np.random.Generator, cfg: SyntheticConfig
) -> tuple[np.ndarray, np.ndarray, float]:
    """Root path (N, 2) on a circle around the volume centre (as Human3.6M walks), the tangent heading
    (N,) and the roll (degrees) that leans the body into the curve: atan(v^2 / (g r))."""
    direction = rng.choice([-1.0, 1.0])  # +1: anticlockwise, the centre on the left
    theta = rng.uniform(0, 2 * np.pi) + direction * speed * t / radius  # (N,)
    xy = np.asarray(cfg.volume_center) + radius * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    lean = -direction * np.rad2deg(np.arctan(speed**2 / (9.81 * radius)))  # roll < 0 leans left
    return xy, np.rad2deg(theta + direction * np.pi / 2), float(lean)


def _gait(t: np.ndarray, rng: np.random.Generator, cfg: SyntheticConfig, run: bool) -> _Clip:
    """Walking or jogging along a circle: legs and arms in antiphase, knees bending in the swing."""
    n = len(t)
    a = _rest(n, rng)
    freq = rng.uniform(1.3, 1.5) if run else rng.uniform(0.8, 1.0)  # strides per second
    speed = rng.uniform(1.8, 2.5) if run else freq * rng.uniform(1.2, 1.5)  # m/s
    ph = 2 * np.pi * freq * t + rng.uniform(0, 2 * np.pi)
    hip_amp = rng.uniform(30, 40) if run else rng.uniform(18, 25)
    knee_amp = rng.uniform(70, 90) if run else rng.uniform(45, 60)
    arm_amp = rng.uniform(25, 40) if run else rng.uniform(10, 25)
    for s, off in (("r", 0.0), ("l", np.pi)):
        a[f"hip_flex_{s}"] = (15 if run else 8) + hip_amp * np.sin(ph + off)
        # The knee bends most in mid-swing, a little before the hip's peak flexion.
        a[f"knee_{s}"] = (15 if run else 5) + knee_amp * ((1 + np.sin(ph + off + 0.9)) / 2) ** 2
        a[f"shoulder_flex_{s}"] = (10 if run else 3) + arm_amp * np.sin(ph + off + np.pi)  # opposite arm
        a[f"elbow_{s}"] = (rng.uniform(75, 95) if run else a[f"elbow_{s}"]) + 8 * np.sin(ph + off + np.pi)
    a["spine_twist"] = -rng.uniform(3, 8) * np.sin(ph)
    a["pelvis_roll"] = rng.uniform(1, 4) * np.sin(2 * ph)
    if run:
        a["spine_bend"] = a["spine_bend"] + rng.uniform(5, 12)
    radius = (rng.uniform(0.7, 0.9) if run else rng.uniform(0.45, 0.85)) * cfg.volume_radius
    xy, heading, lean = _circle_path(t, speed, radius, rng, cfg)
    a["pelvis_roll"] = a["pelvis_roll"] + lean
    heading = heading + rng.uniform(2, 5) * np.sin(ph)  # pelvis yaw oscillation
    # Flight while the legs are spread most (half of each step): the root rises above floor contact.
    bounce = rng.uniform(0.02, 0.05) * np.maximum(-np.cos(2 * ph), 0.0) ** 2 if run else None
    return _Clip(a, heading, xy, bounce)


def _walk(t: np.ndarray, rng: np.random.Generator, cfg: SyntheticConfig) -> _Clip:
    """Walking along a circle around the volume centre."""
    return _gait(t, rng, cfg, run=False)


def _jog(t: np.ndarray, rng: np.random.Generator, cfg: SyntheticConfig) -> _Clip:
    """Jogging along a circle, with a flight phase."""
    return _gait(t, rng, cfg, run=True)


def _wave(t: np.ndarray, rng: np.random.Generator, cfg: SyntheticConfig) -> _Clip:
    """Waving with one or both raised arms, or swinging both arms forwards and back."""
    a = _rest(len(t), rng)
    style = rng.choice(["left", "right", "both", "swing"])
    freq = rng.uniform(1.5, 2.5)
    ph = 2 * np.pi * freq * t + rng.uniform(0, 2 * np.pi)
    if style == "swing":
        amp, freq_swing = rng.uniform(30, 70), rng.uniform(0.6, 1.2)
        sw = 2 * np.pi * freq_swing * t + rng.uniform(0, 2 * np.pi)
        a["shoulder_flex_l"] = 15 + amp * np.sin(sw)
        a["shoulder_flex_r"] = 15 + amp * np.sin(sw + rng.choice([0.0, np.pi]))
    else:
        for s in ("lr" if style == "both" else style[0]):
            a[f"shoulder_abd_{s}"] = np.full(len(t), rng.uniform(70, 120))
            a[f"shoulder_flex_{s}"] = np.full(len(t), rng.uniform(0, 40))
            a[f"shoulder_rot_{s}"] = np.full(len(t), rng.uniform(50, 90))  # forearm up
            a[f"elbow_{s}"] = rng.uniform(40, 70) + rng.uniform(20, 35) * np.sin(ph)
    a["pelvis_roll"] = rng.uniform(0, 3) * np.sin(2 * np.pi * 0.5 * t + rng.uniform(0, 2 * np.pi))
    return _Clip(a, np.full(len(t), rng.uniform(0, 360)))


def _squat(t: np.ndarray, rng: np.random.Generator, cfg: SyntheticConfig) -> _Clip:
    """Down-and-up, from a knee-led squat (mix 0) to a hip-led bend with straight legs (mix 1)."""
    a = _rest(len(t), rng)
    g = (1 - np.cos(2 * np.pi * rng.uniform(0.4, 0.8) * t + rng.uniform(0, 2 * np.pi))) / 2  # (N,) in [0, 1]
    depth, mix = rng.uniform(0.5, 1.0) * g, rng.uniform(0, 1)
    pitch = depth * (25 + 35 * mix)
    # Hip flexion relative to the pelvis = thigh's forward angle in the world + pelvis pitch.
    thigh_world = depth * (85 * (1 - mix) + 5 * mix)
    knee = depth * (120 * (1 - mix) + 10 * mix)
    bend = depth * (10 + 25 * mix)
    a["pelvis_pitch"] = a["pelvis_pitch"] + pitch
    a["spine_bend"] = a["spine_bend"] + bend
    a["head_pitch"] = a["head_pitch"] - 0.5 * (pitch + bend) * (1 - mix)  # look ahead while squatting
    for s in "lr":
        a[f"hip_flex_{s}"] = a[f"hip_flex_{s}"] + thigh_world + pitch
        a[f"knee_{s}"] = a[f"knee_{s}"] + knee
        # Arms forwards for balance in a squat, hanging down (world vertical) in a bend.
        balance = depth * rng.uniform(40, 90) * (1 - mix)
        a[f"shoulder_flex_{s}"] = a[f"shoulder_flex_{s}"] + balance + mix * (pitch + bend)
    return _Clip(a, np.full(len(t), rng.uniform(0, 360)))


def _turn(t: np.ndarray, rng: np.random.Generator, cfg: SyntheticConfig) -> _Clip:
    """Turning in place with small steps."""
    a = _rest(len(t), rng)
    u = t / max(t[-1], 1e-9)
    turn = rng.choice([-1.0, 1.0]) * rng.uniform(90, 240)
    heading = rng.uniform(0, 360) + turn * (1 - np.cos(np.pi * u)) / 2
    ph = 2 * np.pi * rng.uniform(1.5, 2.0) * t + rng.uniform(0, 2 * np.pi)
    for s, off in (("r", 0.0), ("l", np.pi)):
        a[f"hip_flex_{s}"] = a[f"hip_flex_{s}"] + 12 * np.maximum(np.sin(ph + off), 0.0) ** 2
        a[f"knee_{s}"] = a[f"knee_{s}"] + 25 * np.maximum(np.sin(ph + off), 0.0) ** 2
        a[f"shoulder_flex_{s}"] = a[f"shoulder_flex_{s}"] + 6 * np.sin(ph + off + np.pi)
    a["spine_twist"] = np.sign(turn) * rng.uniform(0, 12) * np.sin(np.pi * u)  # the torso leads the turn
    a["head_yaw"] = np.sign(turn) * rng.uniform(0, 25) * np.sin(np.pi * u)  # the head looks into it
    return _Clip(a, heading)


def _reach(t: np.ndarray, rng: np.random.Generator, cfg: SyntheticConfig) -> _Clip:
    """One arm reaching out to a random direction and back."""
    a = _rest(len(t), rng)
    g = (1 - np.cos(2 * np.pi * rng.uniform(0.5, 1.0) * t + rng.uniform(0, 2 * np.pi))) / 2
    s = rng.choice(["l", "r"])
    flex, abd = rng.uniform(30, 160), rng.uniform(0, 70)
    a[f"shoulder_flex_{s}"] = a[f"shoulder_flex_{s}"] * (1 - g) + flex * g
    a[f"shoulder_abd_{s}"] = a[f"shoulder_abd_{s}"] * (1 - g) + abd * g
    a[f"shoulder_rot_{s}"] = a[f"shoulder_rot_{s}"] * (1 - g) + rng.uniform(-30, 30) * g
    a[f"elbow_{s}"] = 70 * (1 - g) + rng.uniform(0, 20) * g  # the arm extends towards the target
    a["spine_twist"] = (1 if s == "r" else -1) * rng.uniform(0, 25) * g  # shoulder forwards
    low = max(0.0, (90 - flex) / 60)  # low reaches bend the trunk
    a["spine_bend"] = a["spine_bend"] + low * rng.uniform(0, 35) * g
    a["head_pitch"] = a["head_pitch"] + (90 - flex) / 3 * g
    for side in "lr":
        a[f"knee_{side}"] = a[f"knee_{side}"] + low * rng.uniform(0, 30) * g
        a[f"hip_flex_{side}"] = a[f"hip_flex_{side}"] + low * rng.uniform(0, 20) * g
    return _Clip(a, np.full(len(t), rng.uniform(0, 360)))


MOTION_MODELS: dict[str, Callable[[np.ndarray, np.random.Generator, SyntheticConfig], _Clip]] = {
    "Walk": _walk, "Jog": _jog, "Wave": _wave, "Squat": _squat, "Turn": _turn, "Reach": _reach,
}


# --- from angle curves to world positions ------------------------------------------------------------

def _smoothed_noise(
    rng: np.random.Generator, n: int, count: int, std: float, smooth_frames: float
) -> np.ndarray:
    """``count`` Gaussian-smoothed noise curves (count, n), each with marginal std ``std``."""
    white = rng.standard_normal((count, n))
    if smooth_frames <= 0:
        return std * white
    # Smoothing white noise with kernel w leaves a std of sqrt(sum w^2); divide it out.
    radius = int(4.0 * smooth_frames + 0.5)
    x = np.arange(-radius, radius + 1)
    w = np.exp(-0.5 * (x / smooth_frames) ** 2)
    w /= w.sum()
    return std / np.sqrt(np.sum(w**2)) * gaussian_filter1d(white, smooth_frames, axis=1, mode="reflect")


def subject_bones(subject: str, cfg: SyntheticConfig, seed: int) -> dict[int, float]:
    """Bone lengths (metres, by child joint) of one synthetic person: overall scale x per-bone factors."""
    rng = np.random.default_rng([seed, zlib.crc32(subject.encode())])
    scale = 1.0 + np.clip(cfg.height_std * rng.standard_normal(), -3 * cfg.height_std, 3 * cfg.height_std)
    bones = {}
    for child in sorted(BONE_LENGTHS_M):
        if child in MIRROR_BONE.values():
            continue  # left bones copy their right twins below
        factor = 1.0 + np.clip(cfg.bone_std * rng.standard_normal(), -3 * cfg.bone_std, 3 * cfg.bone_std)
        bones[child] = BONE_LENGTHS_M[child] * scale * factor
    for right, left in MIRROR_BONE.items():
        bones[left] = bones[right]
    return bones


def _place(rel: np.ndarray, clip: _Clip, rng: np.random.Generator, cfg: SyntheticConfig) -> np.ndarray:
    """World positions (N, 17, 3) from root-relative ones: root path in x, y; lowest point on the floor."""
    centre = np.asarray(cfg.volume_center, dtype=np.float64)
    if clip.path_xy is None:
        # Feet planted: the midpoint of the ankles stays on a random spot of the inner half of the volume.
        r, phi = 0.5 * cfg.volume_radius * np.sqrt(rng.uniform()), rng.uniform(0, 2 * np.pi)
        anchor = centre + r * np.array([np.cos(phi), np.sin(phi)])
        root_xy = anchor - rel[:, [3, 6], :2].mean(axis=1)  # (N, 2)
    else:
        root_xy = clip.path_xy
    far = np.linalg.norm(root_xy - centre, axis=-1).max()
    if far > cfg.volume_radius:
        root_xy = centre + (root_xy - centre) * (cfg.volume_radius / far)
    # Ankles at ANKLE_HEIGHT_M when on the floor, and no joint below the floor (z = 0).
    lowest_ankle = rel[:, [3, 6], 2].min(axis=1)
    lowest = rel[:, :, 2].min(axis=1)
    root_z = np.maximum(ANKLE_HEIGHT_M - lowest_ankle, 0.02 - lowest)  # (N,)
    if clip.bounce is not None:
        root_z = root_z + clip.bounce
    root = np.concatenate([root_xy, root_z[:, None]], axis=-1)  # (N, 3)
    return rel + root[:, None]


def generate_clip(
    motion: str, bones: Mapping[int, float], cfg: SyntheticConfig, rng: np.random.Generator
) -> np.ndarray:
    """One clip of ``motion``: world positions (frames_per_clip, 17, 3) in metres, z up."""
    t = np.arange(cfg.frames_per_clip) / cfg.fps
    clip = MOTION_MODELS[motion](t, rng, cfg)
    noise = _smoothed_noise(
        rng, len(t), len(ANGLE_NAMES), cfg.angle_noise_deg, cfg.angle_noise_smooth_s * cfg.fps
    )  # (angles, N)
    angles = clip_to_limits({k: clip.angles[k] + noise[i] for i, k in enumerate(ANGLE_NAMES)})
    rel = forward_kinematics(angles, clip.heading, bones)  # (N, 17, 3) root at the origin
    return _place(rel, clip, rng, cfg)


def generate_synthetic(
    clips_per_subject: Mapping[str, int], config: SyntheticConfig = SyntheticConfig(), seed: int = 0
) -> dict[str, dict[str, np.ndarray]]:
    """``positions_3d`` = {subject: {"<Motion> <k>": (N, 17, 3) float32 world metres, z up}}.

    Motions are dealt in turn over the clips of the subjects, in the order given, so every motion gets
    about the same number of clips; ``k`` counts a subject's clips of one motion from 1. Each person's
    bones depend on (seed, subject), each clip on (seed, subject, clip name) and the config only.
    """
    out: dict[str, dict[str, np.ndarray]] = {}
    dealt = 0
    for subject, count in clips_per_subject.items():
        bones = subject_bones(subject, config, seed)
        seen: dict[str, int] = {}
        clips = {}
        for _ in range(int(count)):
            motion = config.motions[dealt % len(config.motions)]
            dealt += 1
            seen[motion] = seen.get(motion, 0) + 1
            name = f"{motion} {seen[motion]}"
            rng = np.random.default_rng([seed, zlib.crc32(subject.encode()), zlib.crc32(name.encode())])
            clips[name] = generate_clip(motion, bones, config, rng).astype(np.float32)
        out[subject] = clips
    return out
