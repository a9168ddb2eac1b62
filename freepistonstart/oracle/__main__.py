"""python -m freepistonstart.oracle --env ENV_ID --seed N --json FILE: solve one episode."""

import sys

from freepistonstart.oracle.cli import main

sys.exit(main())
