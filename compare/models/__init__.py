"""Continuum models set against the DEM data: the STZ fit (`stz_fit`), the paper's section-IV estimates
(`estimates`), the NGF fit (`ngf_fit`), STZ against NGF (`contest`), the stress law (`stress_law`), the fabric-to-m
map (`fabric_to_m`) and how well m tracks it (`tracking`).

Imports: the models (stz, ngf), stats/, runs/ and the layers below.
"""
