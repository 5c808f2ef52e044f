"""vesselsim's differentiable workflows: gain tuning, identification and Monte Carlo.

- `tuning.design`: the DP and observer gains of `vesselsim.gains` as unconstrained
  parameters that always map to positive, stable gains.
- `tuning.scenarios`: vmap batches of sea states and load cases for the tuning cost.
- `tuning.cost`: the documented closed-loop cost and its batched value and gradient.
- `tuning.tune_dp`: optax gradient descent of the DP and observer gains.

Each script is importable and runs as `python -m tuning.<name> --help`.
"""
