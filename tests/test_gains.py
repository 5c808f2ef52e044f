"""The DP and observer design numbers, their limits and the gains file."""

import json

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vesselsim.cli import main
from vesselsim.control.design import (
    DESIGN_FIELDS,
    apply_design,
    check_design,
    default_design,
    load_gains,
    save_gains,
)
from vesselsim.reference import default_dp_controller
from vesselsim.user_input import run_command


def test_the_default_design_is_the_default_controller():
    built = apply_design(default_design(), default_dp_controller())
    for a, b in zip(
        jax.tree_util.tree_leaves(built),
        jax.tree_util.tree_leaves(default_dp_controller()),
        strict=True,
    ):
        np.testing.assert_allclose(a, b, rtol=1e-14, atol=0)


def test_apply_design_follows_pole_placement():
    design = eqx.tree_at(
        lambda d: (d.omega_n, d.zeta),
        default_design(),
        (jnp.array([0.05, 0.07, 0.09]), jnp.array([0.8, 1.0, 1.2])),
    )
    ctrl = apply_design(design, default_dp_controller())
    mass, damping = np.asarray(ctrl.observer.mass), np.asarray(ctrl.observer.damping)
    w, z = np.asarray(design.omega_n), np.asarray(design.zeta)
    np.testing.assert_allclose(ctrl.dp.kp, mass * w**2, rtol=1e-12)
    np.testing.assert_allclose(ctrl.dp.kd, 2 * z * w * mass - damping, rtol=1e-12)


def test_gains_file_round_trip(tmp_path):
    design = eqx.tree_at(lambda d: d.omega_n, default_design(), default_design().omega_n * 1.3)
    path = save_gains(design, tmp_path / "g.json", 8.0, {"note": "x"})
    doc = json.loads(path.read_text())
    assert set(DESIGN_FIELDS) <= set(doc) and doc["units"]["omega_n"].endswith("[rad/s]")
    back = load_gains(path, 8.0)
    for name in DESIGN_FIELDS:
        np.testing.assert_array_equal(getattr(back, name), getattr(design, name))


def _write(tmp_path, **changes):
    doc = json.loads(save_gains(default_design(), tmp_path / "ok.json", 8.0).read_text())
    doc.update(changes)
    for key in [k for k, v in changes.items() if v is None]:
        del doc[key]
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"format": "other"}, 'must have "format"'),
        ({"zeta": None}, r"lacks \['zeta'\]"),
        ({"omega_n": [0.06, -0.06, 0.08]}, r"omega_n .* must lie in \(0"),
        ({"integral_ratio": [0.1, 0.1, 5.0]}, r"integral_ratio .* must lie in"),
        ({"cutoff_ratio": [1.2, 0.9, 1.2]}, r"cutoff_ratio .* must lie in \(1"),
        ({"k3_ratio": [0.1, 0.1, 2.0]}, r"k3_ratio .* must lie in"),
        ({"k4_rate": [0.1, 0.1]}, r"k4_rate must have shape \(3,\)"),
    ],
)
def test_bad_gains_files_are_refused(tmp_path, changes, message):
    with pytest.raises(ValueError, match=message):
        load_gains(_write(tmp_path, **changes), 8.0)


def test_bad_files_and_design_period(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        load_gains(tmp_path / "none.json", 8.0)
    (tmp_path / "x.json").write_text("{not json")
    with pytest.raises(ValueError, match="is not JSON"):
        load_gains(tmp_path / "x.json", 8.0)
    with pytest.raises(ValueError, match="tp must be > 0"):
        check_design(default_design(), 0.0)


def test_case_study_gains_option_refuses_a_bad_file(tmp_path, capsys):
    argv = ["case-study", "--gains", str(tmp_path / "none.json"), "--out", str(tmp_path)]
    code = run_command("vesselsim", main, argv)
    err = capsys.readouterr().err
    assert code == 2
    assert "--gains" in err and "does not exist" in err
