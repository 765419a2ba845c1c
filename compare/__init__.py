"""Analysis of LIGGGHTS Couette runs against the STZ model.

Layout (the pipeline, left to right):
    compare.io           one reader module per LIGGGHTS output format (the only code that opens dumps)
    compare.geometry     the cell: centre, radii, rings, cylindrical basis
    compare.observables  pure functions on arrays: ring kinematics, torque, fabric, stress
    compare.fabric_to_m, compare.fit, compare.figures, compare.report
    compare.pipeline     the one place that orchestrates stages and caches
    compare.commands     the command line, one module per subcommand
"""
