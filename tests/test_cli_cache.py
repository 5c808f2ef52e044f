"""The command line's equinox error mode and the persistent compilation cache.

Each check runs in a new Python process: equinox reads EQX_ON_ERROR once, at import.
"""

import json
import os
import subprocess
import sys
import textwrap

import pytest


def _run(code: str, env_extra: dict, tmp_path) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "EQX_ON_ERROR"}
    env.update(env_extra)
    out = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_console_entry_sets_the_nan_mode_unless_the_user_chose_one(tmp_path):
    code = """
        import json, os, sys
        from vesselsim.cli import console_main
        sys.argv = ["vesselsim", "demo", "--duration", "-1"]
        rc = console_main()
        import equinox._errors as errors
        print(json.dumps({"rc": rc, "env": os.environ["EQX_ON_ERROR"], "eqx": errors.EQX_ON_ERROR}))
    """
    assert _run(code, {}, tmp_path) == {"rc": 2, "env": "nan", "eqx": "nan"}
    chosen = _run(code, {"EQX_ON_ERROR": "raise"}, tmp_path)
    assert chosen == {"rc": 2, "env": "raise", "eqx": "raise"}


def test_a_tuning_subcommand_keeps_the_error_mode_it_had_as_its_own_script(tmp_path):
    """`vesselsim tune-dp …` runs in equinox's mode of `python -m tuning.tune_dp`: the
    nan mode is the library's commands' only."""
    code = """
        import json, os, sys
        from vesselsim.cli import console_main
        sys.argv = ["vesselsim", "tune-dp", "--iterations", "0"]
        rc = console_main()
        print(json.dumps({"rc": rc, "env": os.environ.get("EQX_ON_ERROR")}))
    """
    assert _run(code, {}, tmp_path) == {"rc": 2, "env": None}


_SOLVE = """
    import json, os, pathlib
    import diffrax, equinox as eqx, jax, jax.numpy as jnp
    import vesselsim
    jax.config.update("jax_compilation_cache_dir", os.environ["CACHE"])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)

    @eqx.filter_jit
    def decay_solve(ts, y0):
        term = diffrax.ODETerm(lambda t, y, args: -y)
        return diffrax.diffeqsolve(
            term, diffrax.Tsit5(), ts[0], ts[-1], 0.1, y0, saveat=diffrax.SaveAt(ts=ts),
            throw=False,
        ).ys

    ys = decay_solve(jnp.linspace(0.0, 1.0, 5), jnp.ones(2))
    names = [p.name for p in pathlib.Path(os.environ["CACHE"]).iterdir()]
    print(json.dumps({
        "cached": any("decay_solve" in n for n in names),
        "y1": float(ys[-1, 0]),
    }))
"""


@pytest.mark.parametrize("mode, cached", [("nan", True), ("raise", False)])
def test_a_solve_with_save_times_is_cached_only_without_host_callbacks(tmp_path, mode, cached):
    """diffrax checks traced save times with equinox runtime checks; in "raise" mode they
    are host callbacks and JAX keeps such a program out of the persistent cache."""
    out = _run(_SOLVE, {"EQX_ON_ERROR": mode, "CACHE": str(tmp_path / "cache")}, tmp_path)
    assert out["cached"] is cached
    assert out["y1"] == pytest.approx(float(__import__("math").exp(-1.0)), rel=1e-4)


def test_a_failed_solve_is_still_reported_in_nan_mode(tmp_path):
    """Failures reach us as diffrax result codes (throw=False), which EQX_ON_ERROR does
    not touch: `check_run` of the closed loop and `check_trajectory` both read them."""
    code = """
        import json
        import jax.numpy as jnp
        import vesselsim as vs
        mb = vs.reference_multibody()
        q0 = jnp.zeros(mb.n).at[6:].set(vs.reference_crane_angles())
        omega0 = jnp.zeros(mb.n).at[6].set(0.3)
        try:
            vs.simulate_multibody(mb, q0, omega0, jnp.linspace(0.0, 10.0, 3), max_steps=4)
            message = ""
        except vs.SimulationError as err:
            message = str(err)
        print(json.dumps({"message": message}))
    """
    out = _run(code, {"EQX_ON_ERROR": "nan"}, tmp_path)
    assert "max_steps" in out["message"]
