"""``python -m fts_gym.cli`` runs the ``fts-gym`` command line (as ``python -m fts_gym`` does)."""

import sys

from fts_gym.cli import main

sys.exit(main())
