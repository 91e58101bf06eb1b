"""Site-specific maps of dynamics that EgoNeMo is compared with (the paper's baselines).

Each is built from a place's own observed motion, in the frame of those observations (the
world frame of the place's sequences), and is a :class:`~egonemo.field.MoDField`:

- :mod:`egonemo.baselines.cliff_build`: a CLiFF-map (mean-shift + EM per grid location),
  written as the CLiFF CSV that :func:`egonemo.load_cliff_map` reads;
- :mod:`egonemo.baselines.nemo`: NeMo-map, a learnable feature grid decoded into an SWGMM;
- :mod:`egonemo.baselines.bff`: Bayesian floor fields, counts of 8 directions per cell with a
  Dirichlet prior.
"""
