"""``python -m gcs``: the same as the ``gcs`` console script."""

import sys

from gcs.cli import main

if __name__ == "__main__":
    sys.exit(main())
