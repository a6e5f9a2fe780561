"""Thin wrapper: `python train.py ...` = `drpose-train ...` (see README)."""

from drpose.cli.train import main

if __name__ == "__main__":
    main()
