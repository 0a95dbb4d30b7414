"""``python -m rfdan``: the same as the ``rfdan`` console script (and ``python -m rfdan.cli``).

Not a paper concept; the command line's second door, for an environment whose scripts are
not on the PATH (a notebook's kernel, ``sys.executable`` in a subprocess)."""
from rfdan.cli import main

if __name__ == "__main__":
    main()
