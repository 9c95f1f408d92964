"""``python -m consensus_sim``: the same as ``consensus-batch``."""

import sys

from consensus_sim.cli import main

sys.exit(main())
