"""What the lifter sees of a frame: the whole image, or a virtual crop around a small person.

The lifter was trained on people whose 2D keypoint box (its longer side) is about a third of the image
width: on the CMU benchmark's detector 2D (1000 px Human3.6M images) the median is 0.35 of the width,
5-95 % 0.26-0.49. Normalised by the whole image, a pedestrian 80 px tall in a 768 px video spans 0.10:
to the lifter that is a person far outside its training, and it answers with a shrunken, bent pose.

With ``framing=person`` (predict.py's default) a frame whose person spans less than TRAINING_PERSON_SHARE
of the width is seen through a virtual crop centred on the person's keypoint box, with the image's aspect
ratio and a width where they span exactly that share. A crop is only a shift of the image: the camera
keeps its focal length in pixels and its principal point moves with the crop's corner, so the root
estimate and the reprojection of the hypotheses (JPMA) stay those of the real camera. People who are
large enough, and every frame with ``framing=image``, are normalised by the whole image as before.
In a sequence the person's size is a running median over ``window`` frames, so the zoom does not flicker:
centred, or with ``causal`` trailing (the frame and the ``window - 1`` before it, no future frame).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drpose.inference.keypoints import Intrinsics

# Median (longer side of the H36M-17 keypoint box) / image width of the CMU detector 2D inputs (every 20th
# frame of every clip and camera, 4,632 poses; 5 % / 95 %: 0.26 / 0.49).
TRAINING_PERSON_SHARE = 0.35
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
                   share: float = TRAINING_PERSON_SHARE, causal: bool = False) -> Framing:
    """Virtual crops around each frame's person (keypoints ``xy`` (N, 17, 2) pixels, no NaN) where they are small.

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
    origin = np.where(cropped[:, None], (lo + hi) / 2 - crop / 2, 0.0)
    return Framing(origin=origin, size=np.where(cropped[:, None], crop, sizes), full_width=full_w.copy())
