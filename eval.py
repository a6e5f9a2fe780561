"""Thin wrapper: `python eval.py ...` = `drpose-eval ...` (see README)."""

from drpose.cli.eval import main

if __name__ == "__main__":
    main()
