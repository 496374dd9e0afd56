"""``python -m robots_nash``: the same command line as ``robots-nash``."""
import sys

from .cli import main

sys.exit(main())
