"""``python -m bipedcli``."""

import os
import sys

from bipedcli.cli.main import main
from bipedcli.errors import EXIT_INTERRUPTED

code = main()
if code == EXIT_INTERRUPTED:
    # Under ``-m`` CPython re-raises SIGINT at exit (death by signal, not 130) when a
    # KeyboardInterrupt once ended code that C extensions ran with PyRun_*, even though
    # bipedcli handled it; the console script exits 130 either way. Exit directly.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
sys.exit(code)
