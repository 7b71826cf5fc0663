"""The four-axle vehicle on a track FMU (``poro_model.vehicle``), as a script.

    python examples/vehicle/run_vehicle.py track.fmu --out vehicle-output
    python examples/vehicle/run_vehicle.py --synthetic --duration 1

The model, its parameters and the couplings are described in README.md beside this file.
"""

import sys

from poro_model.vehicle import main

if __name__ == "__main__":
    sys.exit(main())
