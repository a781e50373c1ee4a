"""bipedcli: optimize, simulate and analyse planar biped gaits.

The package implements the models, trajectory optimizations, controllers and analyses of the
thesis in ``shared/thesis/thesis.txt`` and keeps every result in a versioned HDF5 gait library
(:mod:`bipedcli.store`).
"""

__version__ = "0.1.0"

#: Bumped by hand whenever a change would alter stored results (part of every cache key).
ALGORITHM_VERSION = 1
