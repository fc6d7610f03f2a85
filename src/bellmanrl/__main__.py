"""``python -m bellmanrl ...`` runs the command line, like the ``bellmanrl`` script."""

import sys

from bellmanrl.cli.main import main

sys.exit(main())
