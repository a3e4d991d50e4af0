"""``python -m fts_gym`` runs the ``fts-gym`` command line."""

import sys

from fts_gym.cli import main

sys.exit(main())
