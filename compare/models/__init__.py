"""Continuum models set against the DEM data: the STZ fit (`stz_fit`), the paper's section-IV estimates
(`estimates`), the NGF fit (`ngf_fit`), STZ against NGF (`contest`), the stress law (`stress_law`), the fabric-to-m
map (`fabric_to_m`) and how well m tracks it (`tracking`); the pieces of a verdict on m that says why (docs/verdict.md):
STZ's m driven along the measured strain and the relax null on any strain (`kinematic`), the split of STZ's loss to a
null into flow, amplitude and m dynamics (`decompose`), the a*-free flip test (`flip`), leave-one-replica-out fits
(`outofsample`).

Imports: the models (stz, ngf), stats/, runs/ and the layers below.
"""
