"""One finished run directory as the analysis sees it: the run and its metadata (`run`), its tidy tables (`tables`),
its protocol with phases, wall travel and steady windows (`protocol`), and the cell's checks (`checks`).

Imports: io/, geometry, observables/, stats/.
"""
