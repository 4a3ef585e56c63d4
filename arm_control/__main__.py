"""`python -m arm_control`: the arm-control command line."""

import sys

from arm_control.cli.main import main

sys.exit(main())
