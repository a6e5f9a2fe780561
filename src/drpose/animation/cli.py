"""``drpose-bvh <prediction.npz> [--output prediction.bvh] [--fps 25]``: a prediction file as a BVH animation."""

from __future__ import annotations

import logging

from drpose.animation.export import held_path, prediction_to_bvh
from drpose.cli.user_errors import OneLineArgumentParser, reports_user_errors


def build_parser() -> OneLineArgumentParser:
    parser = OneLineArgumentParser(prog="drpose-bvh", description=__doc__)
    parser.add_argument("prediction", help="a prediction.npz written by predict.py")
    parser.add_argument("--output", default=None, help="the BVH to write (default: beside the input, .bvh)")
    parser.add_argument("--fps", type=float, default=None,
                        help="frame rate; default the file's own (a video's), required when it has none")
    return parser


@reports_user_errors
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    out = prediction_to_bvh(args.prediction, args.output, args.fps)
    print(f"wrote {out} and {held_path(out).name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
