"""The crane design numbers, their limits, the crane gains file and the tuner's θ."""

import json

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tuning.tune_crane import from_params, to_params
from vesselsim.cli import main
from vesselsim.control.crane import default_crane_controller, joint_inertia
from vesselsim.control.design import (
    CRANE_DESIGN_FIELDS,
    apply_crane_design,
    check_crane_design,
    default_crane_design,
    load_crane_gains,
    save_crane_gains,
)
from vesselsim.reference import reference_crane_angles, reference_model
from vesselsim.user_input import run_command


@pytest.fixture(scope="module")
def crane_and_inertia():
    mb = reference_model(wire=False).multibody
    crane = default_crane_controller(mb, reference_crane_angles())
    return crane, joint_inertia(mb, crane.setpoint)


def test_the_default_design_is_the_default_crane_controller(crane_and_inertia):
    crane, inertia = crane_and_inertia
    built = apply_crane_design(default_crane_design(), crane, inertia)
    for a, b in zip(
        jax.tree_util.tree_leaves(built), jax.tree_util.tree_leaves(crane), strict=True
    ):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=0)


def test_apply_follows_pole_placement_on_each_joint(crane_and_inertia):
    crane, inertia = crane_and_inertia
    design = eqx.tree_at(
        lambda d: (d.omega_n, d.zeta, d.reference_omega),
        default_crane_design(),
        (jnp.array([1.0, 2.0, 4.0]), jnp.array([0.7, 1.0, 1.3]), jnp.array([0.3, 0.4, 0.6])),
    )
    built = apply_crane_design(design, crane, inertia)
    b, w, z = np.asarray(inertia), np.asarray(design.omega_n), np.asarray(design.zeta)
    np.testing.assert_allclose(built.gains.kp, b * w**2, rtol=1e-12)
    np.testing.assert_allclose(built.gains.kd, 2 * z * w * b, rtol=1e-12)
    np.testing.assert_allclose(built.gains.ki, b * w**3 * 0.1, rtol=1e-12)
    np.testing.assert_allclose(built.reference.omega, [0.3, 0.4, 0.6], rtol=1e-12)


def test_every_theta_gives_a_stable_joint_loop(crane_and_inertia):
    """Routh–Hurwitz by the roots of B s³ + K_d s² + K_p s + K_I, for random θ."""
    crane, inertia = crane_and_inertia
    base = to_params(default_crane_design())
    for key in jax.random.split(jax.random.key(5), 20):
        parts = jax.random.split(key, len(base))
        theta = {
            n: base[n] + 2.0 * jax.random.normal(k, (3,)) for n, k in zip(base, parts, strict=True)
        }
        design = from_params(theta)
        check_crane_design(design)
        gains = apply_crane_design(design, crane, inertia).gains
        for j in range(3):
            poly = [float(inertia[j]), float(gains.kd[j]), float(gains.kp[j]), float(gains.ki[j])]
            assert np.max(np.roots(poly).real) < 0
    back = from_params(to_params(default_crane_design()))
    for name in CRANE_DESIGN_FIELDS:
        np.testing.assert_allclose(
            getattr(back, name), getattr(default_crane_design(), name), rtol=1e-12
        )


def test_crane_gains_file_round_trip_and_bad_files(tmp_path):
    design = eqx.tree_at(lambda d: d.omega_n, default_crane_design(), jnp.array([2.0, 3.0, 4.0]))
    path = save_crane_gains(design, tmp_path / "c.json", {"note": "x"})
    back = load_crane_gains(path)
    np.testing.assert_allclose(back.omega_n, [2.0, 3.0, 4.0])
    doc = json.loads(path.read_text())
    assert doc["units"]["omega_n"].endswith("[rad/s]")
    bad = dict(doc, integral_ratio=[0.1, 5.0, 0.1])  # r must stay below 2ζ = 2
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    with pytest.raises(ValueError, match=r"integral_ratio .* must lie in"):
        load_crane_gains(tmp_path / "bad.json")
    short = {k: v for k, v in doc.items() if k != "zeta"}
    (tmp_path / "short.json").write_text(json.dumps(short))
    with pytest.raises(ValueError, match=r"lacks \['zeta'\]"):
        load_crane_gains(tmp_path / "short.json")
    with pytest.raises(ValueError, match="does not exist"):
        load_crane_gains(tmp_path / "none.json")
    (tmp_path / "dp.json").write_text(json.dumps({"format": "vesselsim-dp-gains/1"}))
    with pytest.raises(ValueError, match='"format": "vesselsim-crane-gains/1"'):
        load_crane_gains(tmp_path / "dp.json")


def test_case_study_crane_gains_option_refuses_a_bad_file(tmp_path, capsys):
    argv = ["case-study", "--crane-gains", str(tmp_path / "none.json"), "--out", str(tmp_path)]
    code = run_command("vesselsim", main, argv)
    err = capsys.readouterr().err
    assert code == 2
    assert "--crane-gains" in err and "does not exist" in err
