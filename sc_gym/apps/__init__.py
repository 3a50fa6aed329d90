"""Applications (layer 5, docs/architecture.md): the ``sc-gym`` command line, the paper reproduction and the
physics demo.

* :mod:`sc_gym.apps.cli`: the ``sc-gym`` command tree (``train``, ``evaluate``, ``paper``, ``demo``).
* :mod:`sc_gym.apps.paper`: the paper's Figures 3-8, §5.2 poles and Table 1 on our rig.
* :mod:`sc_gym.apps.demo`: the physics demo (Fig. 3 and Fig. 6 free motion, every impact model).

Nothing below this layer imports it; ``import sc_gym`` does not import it.
"""
