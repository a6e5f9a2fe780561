"""Thin wrapper: `python predict.py ...` = `drpose-predict ...` (see README)."""

from drpose.cli.predict import main

if __name__ == "__main__":
    main()
