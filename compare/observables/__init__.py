"""Observables as pure functions on arrays (no I/O): ring kinematics, wall torque, contact fabric, stress.

    rings         ring angular velocity omega with its SEM (Fig. 1)
    displacement  ring angular displacement phi and u = r phi tracked by id (Fig. 2)
    torque        torque normalisation (Fig. 3) and the drive torque from contacts
    fabric        F = <n (x) n> per ring in cylindrical components, deviator, coordination
    stress        Love-Weber contact stress per ring (eq. 15 vs torque balance)

Every per-ring function returns NaN for a ring with no grains/contacts (never raises for it); callers
warn once per table.
"""
