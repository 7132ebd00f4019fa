"""``python -m sprayplan`` runs the command line."""

import sys

from sprayplan.cli import main

if __name__ == "__main__":
    sys.exit(main())
