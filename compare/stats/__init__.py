"""Statistics on arrays, with no knowledge of runs or models: ensemble intervals across replicas, the block
bootstrap, the null models of m and their skill scores, the stationarity test of a preparation.

Imports: numpy/scipy and each other only (the lowest analysis layer above io/, geometry and observables/).
"""
