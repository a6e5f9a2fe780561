"""How tall the predicted people stand: the median head-to-feet height of a prediction.npz (issue 24 item 5).

    python scripts/pose_height.py <prediction.npz> [<prediction.npz> ...]

The height of a frame is the distance from the head (joint 10, the top of the head) to the midpoint of the two
feet (joints 3 and 6) of ``pose_3d``, in mm; the median is over the frames flagged ``valid``. A lifter that
sees a person far smaller than its training people answers with a shrunken, bent pose (vtest.avi's
pedestrians without the virtual crop of ``framing=person``: about 0.64 m).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

HEAD, FEET = 10, (3, 6)


def head_to_feet(pose_3d: np.ndarray) -> np.ndarray:
    """(N,) head-to-feet heights of poses (N, 17, 3)."""
    feet = pose_3d[:, list(FEET)].mean(axis=1)
    return np.linalg.norm(pose_3d[:, HEAD] - feet, axis=-1)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    p.add_argument("files", type=Path, nargs="+")
    for path in p.parse_args().files:
        with np.load(path, allow_pickle=False) as out:
            valid = out["valid"].astype(bool)
            h = head_to_feet(out["pose_3d"].astype(np.float64))[valid]
            crops = out["crop_size"][valid, 0] < out["image_size"][valid, 0]
        print(f"{path}: median head-to-feet height {np.median(h):.0f} mm (5-95 % {np.percentile(h, 5):.0f}-"
              f"{np.percentile(h, 95):.0f}) over {valid.sum()} valid frames, {100 * crops.mean():.1f} % of them cropped")


if __name__ == "__main__":
    main()
