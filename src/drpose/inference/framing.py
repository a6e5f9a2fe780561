"""What the lifter sees of a frame: the whole image, or a virtual crop around a small person.

The lifter was trained on people whose 2D keypoint box (its longer side) is about a third of the image
width: on the CMU benchmark's detector 2D (1000 px Human3.6M images) the training people's median is 0.354 of
the width, 5-95 % 0.270-0.488 (``scripts/person_share.py``). Normalised by the whole image, a pedestrian 80 px
tall in a 768 px video spans 0.10: to the lifter that is a person far outside its training, and it answers
with a shrunken, bent pose.

With ``framing=person`` (predict.py's default) a frame whose person spans less than the training range's lower
end (TRAINING_PERSON_SHARE_LOW, its 5th percentile) is seen through a virtual crop with the image's aspect
ratio and a width where they span exactly that share: the least enlargement that brings them into the range
the lifter knows. A person inside that range is left as they are. Where the crop lies: a lifter trained on
the benchmark's cameras reads the viewing direction from where the person stands in the image, so for a small
enlargement (up to CENTRED_FROM, 1.5x: people as small as camera-distance augmentation makes the training
people) the image is enlarged about the person, who keeps their normalised position; a person far smaller than
any training person (from CENTRED_AT, 2.5x) comes from a camera unlike the training ones, and the crop is
centred on them (seen as if straight ahead); in between the crop moves linearly from one to the other, so the
framing is continuous in the person's size. Measured on the CMU test clips and vtest.avi (docs/results.md,
"predict.py's framing"): centring every crop cost 4-6 mm on CMU people with an unaugmented lifter, enlarging
every one in place left vtest.avi's pedestrians shrunken (1.2-1.3 m). A crop is only a shift of the image:
the camera keeps its focal length in pixels and its principal point moves with the crop's corner, so the root
estimate and the reprojection of the hypotheses (JPMA) stay those of the real camera. Every frame with
``framing=image`` is normalised by the whole image.
In a sequence the person's size is a running median over ``window`` frames, so the zoom does not flicker:
centred, or with ``causal`` trailing (the frame and the ``window - 1`` before it, no future frame).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drpose.inference.keypoints import Intrinsics

# 5th percentile of (longer side of the H36M-17 keypoint box) / image width over the CMU benchmark's training
# people (detector 2D, every frame and camera, 70,860 poses; median 0.354; scripts/person_share.py).
TRAINING_PERSON_SHARE_LOW = 0.27
# Up to 1.5x (people down to 0.27 / 1.5 = 0.18 of the width, as small as augment.distance's farthest, x1.5,
# makes the training people) the crop enlarges the person where they are; from 2.5x (0.11) on it centres
# them; in between it moves them part of the way.
CENTRED_FROM, CENTRED_AT = 1.5, 2.5
MAX_ZOOM = 20.0  # a crop is at least 1/20 of the image width (a degenerate, point-like "person")
FRAMINGS = ("person", "image")


@dataclass(frozen=True)
class Framing:
    """Per frame, the virtual image the lifter sees: its top-left corner and size in image pixels."""

    origin: np.ndarray  # (N, 2) x, y of the crop's top-left corner (0, 0 for the whole image)
    size: np.ndarray  # (N, 2) width, height (the image's own where there is no crop)
    full_width: np.ndarray  # (N,) the image widths

    @property
    def zoom(self) -> np.ndarray:
        """(N,) how much the crop enlarges the person: 1 for the whole image."""
        return self.full_width / self.size[:, 0]

    def to_model(self, xy: np.ndarray) -> np.ndarray:
        """Pixels (N, 17, 2) to the model's normalised units in each frame's virtual image, float32.

        The rule of :func:`drpose.geometry.cameras.normalize_screen_coordinates`: x / w * 2 - (1, h / w).
        """
        w, h = self.size[:, None, 0:1], self.size[:, None, 1:2]  # (N, 1, 1)
        rel = np.asarray(xy, dtype=np.float64) - self.origin[:, None, :]
        out = rel / w * 2.0 - np.concatenate([np.ones_like(w), h / w], axis=-1)
        return out.astype(np.float32)

    def camera_vector(self, i: int, intrinsics: Intrinsics) -> np.ndarray:
        """The camera vector of frame ``i``'s virtual image: the same focal length, the centre moved with the crop."""
        cx, cy = intrinsics.center
        shifted = Intrinsics(intrinsics.focal_length, (cx - float(self.origin[i, 0]), cy - float(self.origin[i, 1])))
        return shifted.camera_vector(float(self.size[i, 0]), float(self.size[i, 1]))  # type: ignore[arg-type]


def whole_images(sizes: np.ndarray) -> Framing:
    """Every frame normalised by its whole image."""
    sizes = np.asarray(sizes, dtype=np.float64)
    return Framing(origin=np.zeros_like(sizes), size=sizes.copy(), full_width=sizes[:, 0].copy())


def running_median(values: np.ndarray, window: int, causal: bool = False) -> np.ndarray:
    """Median of ``values`` over a centred window of ``window`` frames (shorter at the ends), or with ``causal``
    a trailing one (the frame and the ``window - 1`` before it; shorter at the start); 1 = unchanged."""
    if window <= 1 or len(values) <= 1:
        return values.copy()
    before, after = (window - 1, 0) if causal else (window // 2, window // 2)
    return np.array([np.median(values[max(0, i - before): i + after + 1]) for i in range(len(values))])


def person_framing(xy: np.ndarray, sizes: np.ndarray, window: int = 1,
                   share: float = TRAINING_PERSON_SHARE_LOW, causal: bool = False) -> Framing:
    """Virtual crops around each frame's person (keypoints ``xy`` (N, 17, 2) pixels, no NaN) where they span less
    than ``share`` of the width, enlarged until they span ``share``.

    ``sizes`` (N, 2) are the image width and height; ``window`` frames of running median smooth the
    person's size in a sequence (1 for independent photos), trailing with ``causal``.
    """
    xy = np.asarray(xy, dtype=np.float64)
    sizes = np.asarray(sizes, dtype=np.float64)
    if xy.ndim != 3 or xy.shape[2] != 2 or sizes.shape != (len(xy), 2) or not np.isfinite(xy).all():
        raise ValueError(f"person_framing: expected finite keypoints (N, 17, 2) and sizes (N, 2), found "
                         f"{xy.shape} and {sizes.shape}")
    lo, hi = xy.min(axis=1), xy.max(axis=1)  # (N, 2)
    span = running_median((hi - lo).max(axis=1), window, causal)  # (N,) the person's size in pixels
    full_w = sizes[:, 0]
    crop_w = np.clip(span / share, full_w / MAX_ZOOM, full_w)
    cropped = crop_w < full_w
    crop = np.stack([crop_w, crop_w * sizes[:, 1] / full_w], axis=1)  # the image's aspect ratio
    centre = (lo + hi) / 2  # (N, 2) the keypoint box's centre, pixels
    zoom = (full_w / crop_w)[:, None]  # (N, 1)
    in_place = centre * (1.0 - 1.0 / zoom)  # the box centre keeps its normalised position (1x: the whole image)
    centred = centre - crop / 2  # the box centre at the crop's centre
    a = np.clip((zoom - CENTRED_FROM) / (CENTRED_AT - CENTRED_FROM), 0.0, 1.0)  # (N, 1) 0 in place, 1 centred
    origin = np.where(cropped[:, None], (1.0 - a) * in_place + a * centred, 0.0)
    return Framing(origin=origin, size=np.where(cropped[:, None], crop, sizes), full_width=full_w.copy())
