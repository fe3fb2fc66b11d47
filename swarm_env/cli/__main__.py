"""``python -m swarm_env.cli``: the same as the ``swarm-env`` command."""

import sys

from swarm_env.cli import main

sys.exit(main())
