"""Studies over runs: one run's analysis (`analysis`), groups of replicas (`replicas`), the sensitivity table
(`sensitivity`), error against run time (`error_cost`).

Imports: models/, runs/, stats/ and the layers below.
"""
