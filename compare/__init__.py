"""Analysis of LIGGGHTS Couette runs against the STZ model.

Layers, bottom to top; a module imports only from its own layer and the ones above it in this list
(tests/test_layering.py enforces the order):
    compare.io           one reader module per LIGGGHTS format (the only code that opens dumps)
    compare.geometry     the cell: centre, radii, rings, cylindrical basis
    compare.observables  pure functions on arrays: ring kinematics, torque, fabric, stress
    compare.stats        statistics on arrays: ensemble intervals, block bootstrap, null models, stationarity
    compare.runs         one run directory: run + metadata, tidy tables (cached), protocol and windows, checks
    compare.models       STZ fit, section-IV estimates, NGF fit, STZ vs NGF, stress law, fabric-to-m, m tracking
    compare.study        one run's analysis, the cached STZ fits (fits), groups of replicas, the m verdict, the
                         slip variant, sensitivity, error against run time
    compare.report       figure_data (the numbers behind each figure), figures (drawing), the Markdown/HTML report
    compare.pipeline     the one place that orchestrates stages and caches
    compare.commands     the command line, one module per subcommand
"""
