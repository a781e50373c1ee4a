"""``python -m bipedcli``."""

import sys

from bipedcli.cli.main import main

sys.exit(main())
