"""``python -m poro_model.vehicle``: the vehicle example's command line."""

import sys

from .example import main

sys.exit(main())
