"""``python -m agv_fleet`` is ``agv-fleet``."""

import sys

from agv_fleet.cli import main

sys.exit(main())
