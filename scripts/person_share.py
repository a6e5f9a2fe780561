"""How large the people of a 2D file are in the image, per split (issue 24 item 5, predict.py's framing).

    python scripts/person_share.py [<data_2d_cmu_detector.npz>] [--width 1000]

The share is the longer side of a pose's 2D keypoint box over the image width (drpose.inference.framing's
measure; the CMU benchmark's images are 1000 px wide), for every frame and camera of the benchmark's training,
validation and test people (drpose.protocols). Prints the 5 / 50 / 95 % points, the share of frames below
framing.TRAINING_PERSON_SHARE_LOW (the frames predict.py's framing=person crops) and below the training split's 5th
percentile; then the training split's percentiles with augment.distance's rescaling (root distance x U[lo, hi]
on a share p of the rows: a pose's size in the image scales by about 1 / U).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from drpose.inference.framing import TRAINING_PERSON_SHARE_LOW
from drpose.protocols import CMU_FIT_SUBJECTS, CMU_TEST_SUBJECTS, CMU_VAL_SUBJECTS

REPO = Path(__file__).resolve().parents[1]
DEFAULT_FILE = REPO.parent / "shared" / "data" / "cmu" / "data_2d_cmu_detector.npz"  # ../shared, as the other scripts


def shares(poses: dict, subjects: list[str], width: float) -> np.ndarray:
    out = []
    for subject in subjects:
        for cameras in poses[subject].values():
            for kp in cameras:  # (frames, 17, 2) pixels
                span = np.maximum(np.ptp(kp[..., 0], axis=1), np.ptp(kp[..., 1], axis=1))
                out.append(span / width)
    return np.concatenate(out)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    p.add_argument("file", type=Path, nargs="?", default=DEFAULT_FILE)
    p.add_argument("--width", type=float, default=1000.0)
    p.add_argument("--distance", type=float, nargs=2, default=[0.8, 1.5], help="augment.distance.range")
    p.add_argument("--p", type=float, default=0.5, help="augment.p")
    args = p.parse_args()
    poses = np.load(args.file, allow_pickle=True)["positions_2d"].item()
    splits = {"train": shares(poses, list(CMU_FIT_SUBJECTS), args.width),
              "val": shares(poses, list(CMU_VAL_SUBJECTS), args.width),
              "test": shares(poses, list(CMU_TEST_SUBJECTS), args.width)}
    low = np.percentile(splits["train"], 5)
    print(f"{args.file}: share = longer side of the keypoint box / {args.width:g} px")
    for name, x in splits.items():
        q = np.percentile(x, [5, 50, 95])
        print(f"{name}: {len(x)} poses, 5/50/95 % {q[0]:.3f} / {q[1]:.3f} / {q[2]:.3f}, "
              f"below {TRAINING_PERSON_SHARE_LOW} (cropped by framing=person) {100 * (x < TRAINING_PERSON_SHARE_LOW).mean():.1f} %, "
              f"below the training 5 % ({low:.3f}) {100 * (x < low).mean():.1f} %")
    rng = np.random.default_rng(0)
    train = splits["train"]
    scaled = np.where(rng.random(len(train)) < args.p, train / rng.uniform(*args.distance, len(train)), train)
    q = np.percentile(scaled, [5, 50, 95])
    print(f"train with augment.distance {args.distance} on p={args.p}: 5/50/95 % {q[0]:.3f} / {q[1]:.3f} / {q[2]:.3f}")


if __name__ == "__main__":
    main()
