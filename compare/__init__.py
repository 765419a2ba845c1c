"""Analysis of LIGGGHTS Couette runs against the STZ model.

Layout (the pipeline, left to right):
    compare.io           one reader module per LIGGGHTS format (the only code that opens dumps)
    compare.geometry     the cell: centre, radii, rings, cylindrical basis
    compare.run          a finished run directory (meta.json) as the analysis sees it
    compare.observables  pure functions on arrays: ring kinematics, torque, fabric, stress
    compare.tables       tidy tables per run, cached
    compare.analysis     protocol, steady state, fit data and the paper's observations from the tables
    compare.estimates    the paper's section-IV steady-state estimates
    compare.fit          the STZ fit (model, data, minimiser, result)
    compare.fabric_to_m, compare.tracking   m_DEM = a_rt / a* and how well m follows it
    compare.stress_law, compare.error_cost  sigma_rtheta(r) against eq. 15; error against run time
    compare.figures, compare.report         paper-style figures; Markdown and HTML report
    compare.pipeline     the one place that orchestrates stages and caches
    compare.commands     the command line, one module per subcommand
"""
