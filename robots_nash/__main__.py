"""``python -m robots_nash``: the same command line as ``robots-nash``."""
import sys

from .app.cli import main

sys.exit(main())
