"""Studies built on the model: the paper's case study (`case_study`), its NetCDF, JSON and
report output (`io`), the figures of Fig. 15–21 (`figures`), ready-made DP runs
(`dp_runs`), the lowering (`lowering`, `lowering_io`), the range-of-validity checks
(`validity`) and the free vessel's RAOs (`rao`). Each is a function of a
`vesselsim.scenario.Scenario` (the paper's: `vesselsim.reference.reference_scenario()`);
no core module imports them."""
