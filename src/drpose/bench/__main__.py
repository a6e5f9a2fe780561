"""``python -m drpose.bench``."""

from drpose.bench.cli import main

main()
