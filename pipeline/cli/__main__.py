"""``python -m pipeline.cli``: the same as the ``softik`` command."""

from pipeline.cli import main

main()
