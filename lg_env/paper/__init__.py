"""The seed paper's reproduction: the calibrated plant against the paper's own evidence.

* :mod:`lg_env.paper.reproduction` (``python -m lg_env.paper.reproduction``,
  ``freepiston-validate``): the paper's figures and a table of its targets;
* :mod:`lg_env.paper.calibrate`: the fits of the parameters the paper does not give;
* :mod:`lg_env.paper.resonance`: the paper's Fig. 13 constant-force simulation;
* :mod:`lg_env.paper.force_speed`: the drive's force-speed curve (also the energy-shaping
  starter's force map);
* :mod:`lg_env.paper.parameter_table`: the plant's parameter table as markdown.
"""
