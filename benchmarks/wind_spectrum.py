"""The discretised NPD gusts against an independent quadrature of the spectrum.

For each mean speed: the spectrum's variance over the gust band by QUADPACK
(scipy.integrate.quad of DNV-RP-C205 eq. 2.21 written out here), the discretised gusts'
Σ a_k²/2, and the mean and variance of a 48 h time series of the wind speed at 10 m; and
the band's share of the whole spectrum's variance (its closed form, `npd_variance`).

Run: python benchmarks/wind_spectrum.py [--speeds 5 15 30]
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np
from scipy.integrate import quad

from vesselsim.wind import (
    GUST_FREQUENCY_MAX,
    GUST_FREQUENCY_MIN,
    gust_variance,
    npd_variance,
    wind_field,
    wind_speed,
)


def npd(f, u0, z=10.0):
    """DNV-RP-C205 (2.21) [m²/s² per Hz], from the standard's text."""
    n = 0.468
    ft = 172.0 * f * (z / 10.0) ** (2.0 / 3.0) * (u0 / 10.0) ** -0.75
    return 320.0 * (u0 / 10.0) ** 2 * (z / 10.0) ** 0.45 / (1.0 + ft**n) ** (5.0 / (3.0 * n))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speeds", type=float, nargs="+", default=[5.0, 15.0, 30.0])
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args()
    edges = np.geomspace(GUST_FREQUENCY_MIN, GUST_FREQUENCY_MAX, 5)
    t = jnp.arange(0.0, 48 * 3600.0, 0.5)
    for u0 in args.speeds:
        band = sum(
            quad(npd, a, b, args=(u0,), limit=200)[0]
            for a, b in zip(edges[:-1], edges[1:], strict=True)
        )
        wind = wind_field(u0, 1.0, jax.random.key(args.seed))
        discrete = float(gust_variance(wind))
        u = np.concatenate(
            [np.asarray(jax.vmap(wind_speed, (None, 0))(wind, c)) for c in jnp.split(t, 16)]
        )
        print(
            f"U0 {u0:g} m/s: band variance {band:.6f} m²/s² (quadrature), {discrete:.6f} "
            f"(discretised, {abs(discrete / band - 1):.1e} apart); 48 h series: mean "
            f"{np.mean(u):.4f} m/s ({np.mean(u) / u0 - 1:+.2%}), variance {np.var(u):.4f} "
            f"({np.var(u) / band - 1:+.2%}); the band holds {band / float(npd_variance(u0)):.1%} "
            "of the whole spectrum's variance"
        )


if __name__ == "__main__":
    main()
