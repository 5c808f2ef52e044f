"""`python -m vesselsim` is the `vesselsim` command."""

import sys

from .cli import console_main

sys.exit(console_main())
