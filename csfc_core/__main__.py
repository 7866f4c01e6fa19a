"""``python -m csfc_core`` is the ``csfc`` command."""

import sys

from csfc_core.drivers.cli import main

if __name__ == "__main__":
    sys.exit(main())
