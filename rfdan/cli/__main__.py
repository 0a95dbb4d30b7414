"""``python -m rfdan.cli``: the same as the ``rfdan`` console script."""
from rfdan.cli import main

main()
