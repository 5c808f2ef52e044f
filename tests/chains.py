"""Multibody test subjects beyond the reference crane: a telescopic crane and a 6-joint arm."""

import numpy as np

from vesselsim import Link, Multibody, RigidBody
from vesselsim.multibody import cylinder_inertia
from vesselsim.reference import reference_vessel


def random_spd(rng, scale):
    a = rng.normal(size=(3, 3))
    return scale * (a @ a.T + 3.0 * np.eye(3))


def telescopic_crane() -> Multibody:
    """Slew, luff, a prismatic telescopic boom extension, and a jib."""
    links = [
        Link("revolute", [0, 0, -1], [-35.0, 0.0, -4.9], 10e3, [0, 0, -3.5],
             cylinder_inertia(10e3, 7.0, 0.5, 2), name="king"),
        Link("revolute", [0, 1, 0], [0, 0, -7.0], 6e3, [7.5, 0, 0],
             cylinder_inertia(6e3, 15.0, 0.5, 0), name="boom"),
        Link("prismatic", [1, 0, 0], [5.0, 0, 0], 2e3, [5.0, 0, 0],
             cylinder_inertia(2e3, 10.0, 0.4, 0), name="telescope"),
        Link("revolute", [0, -1, 0], [10.0, 0, 0], 3e3, [5.0, 0, 0],
             cylinder_inertia(3e3, 10.0, 0.5, 0), name="jib"),
    ]  # fmt: skip
    return Multibody(reference_vessel(), links)


def six_joint_arm(seed: int = 0) -> Multibody:
    """An ROV (3 t) with a 6-joint arm: oblique axes, random offsets, CGs and inertias."""
    rng = np.random.default_rng(seed)
    rov = RigidBody(3000.0, [0.1, -0.05, 0.2], random_spd(rng, 300.0), name="rov")
    links = []
    for i in range(6):
        links.append(
            Link(
                "revolute",
                axis=rng.normal(size=3),
                offset=rng.uniform(-1.0, 1.0, size=3),
                mass=rng.uniform(50.0, 500.0),
                cg=rng.uniform(-1.0, 1.0, size=3),
                inertia=random_spd(rng, 10.0),
                name=f"arm{i + 1}",
            )
        )
    return Multibody(rov, links)
