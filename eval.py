"""Thin wrapper: `python eval.py ...` = `drpose-eval ...` (see README)."""

from drpose.eval import main

if __name__ == "__main__":
    main()
