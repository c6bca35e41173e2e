"""``python -m app [options]`` is ``smrac dashboard [options]``."""

import sys

from app.cli import main

if __name__ == "__main__":
    sys.exit(main(["dashboard", *sys.argv[1:]]))
