"""`python -m vesselsim` is the `vesselsim` command."""

import sys

# The signal watcher first: a Ctrl-C during the imports below ends the command cleanly,
# named as typed (`vesselsim.cli.command_prog` checks the name once the commands load).
from .user_input import watch_signals

_given = next((a for a in sys.argv[1:] if not a.startswith("-")), None)
watch_signals(f"vesselsim {_given}" if _given else "vesselsim")

from .cli import console_main  # noqa: E402

sys.exit(console_main())
