"""`python -m vesselsim` is the `vesselsim` command."""

import sys

from .cli import main

sys.exit(main())
