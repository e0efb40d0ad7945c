"""Glossary of the tensor symbols used in every docstring of torch_gvimp.

Shapes are written ``name: (B, N, D) meaning``.  Batch first everywhere.

======  ==============================================================
symbol  meaning
======  ==============================================================
B       batch: seeds / independent plans solved together
N       support states of a trajectory (``n_states``)
D       state dimension, ``D = 2 n`` (configuration and velocity)
n       degrees of freedom of the robot (configuration dimension)
S       collision spheres of the robot
P       quadrature nodes of a rule
J       collision taps per segment (1 + interpolated states)
d       workspace dimension of the SDF (2 or 3)
...     any number of leading (broadcast) axes
======  ==============================================================
"""
