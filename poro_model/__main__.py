"""``python -m poro_model`` runs the command line (same as the ``poro-model`` script)."""

import sys

from .cli import main

sys.exit(main())
