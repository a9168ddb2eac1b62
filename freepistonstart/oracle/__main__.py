"""python -m lg_env.optimal --env ENV_ID --seed N --json FILE: solve one episode."""

import sys

from lg_env.optimal.cli import main

sys.exit(main())
