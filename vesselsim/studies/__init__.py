"""Studies built on the model: the paper's case study (`case_study`), its NetCDF, JSON and
report output (`io`), the figures of Fig. 15–21 (`figures`) and ready-made DP runs
(`dp_runs`). They sit on top of `vesselsim.reference`; no core module imports them."""
