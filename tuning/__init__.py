"""vesselsim's differentiable workflows: gain tuning, identification and Monte Carlo.

- `tuning.design`: the DP and observer gains of `vesselsim.gains` as unconstrained
  parameters that always map to positive, stable gains.
- `tuning.scenarios`: vmap batches of sea states and load cases of a scenario
  (`vesselsim.scenario.Scenario`) for the tuning cost.
- `tuning.cost`: the documented closed-loop cost and its batched value and gradient.
- `tuning.descent`: the gradient descent every tuner shares (Adam with a divergence
  guard) and the held-out comparison of designs.
- `tuning.tune_dp`: optax gradient descent of the DP and observer gains.
- `tuning.tune_crane`: the same for the crane drives and reference model, loaded case.
- `tuning.tune_ahc`: the same for the winch's heave compensation (payout feedback,
  drum-speed PI), a payload held on the wire in waves.
- `tuning.identify`: least-squares identification through the simulator, with
  standard errors, from simulated or measured (CSV, NetCDF) data.
- `tuning.monte_carlo`: batched sea-state studies, operability table and heat-map.

Each workflow is a `vesselsim` subcommand (`vesselsim tune-dp --help`, …, through the
entry points of `tuning.commands`) and also runs as `python -m tuning.<name> --help`.
"""
