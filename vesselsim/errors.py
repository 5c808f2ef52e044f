"""The library's own exception, in a module that imports nothing.

`vesselsim.user_input.run_command` maps `SimulationError` to exit code 3 before any model
code is imported, so that the signal watcher is in place from the first instant of a
command (importing `vesselsim.simulate` imports JAX, seconds). `vesselsim.simulate`
re-exports the same class.
"""


class SimulationError(RuntimeError):
    """A solve failed (step-size collapse, too many steps) or produced non-finite values."""
