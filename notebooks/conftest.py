"""The notebooks as tests (nbmake): which of them run only with `-m slow`."""

import pytest

# Notebooks that compile for minutes on one core: in the slow run, like the tests of the
# workflows they demonstrate (tests/tuning: the tuning gradients, the fits).
SLOW_NOTEBOOKS = {
    # jax.value_and_grad of the closed-loop tuning cost: ~3 min of XLA compile.
    "02_tuning.ipynb",
    # The Levenberg–Marquardt fit through a forward-mode solve: ~2.5 min of compile.
    "03_identification.ipynb",
}


@pytest.hookimpl(tryfirst=True)  # before `-m` deselects by marker
def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name in SLOW_NOTEBOOKS:
            item.add_marker(pytest.mark.slow)
