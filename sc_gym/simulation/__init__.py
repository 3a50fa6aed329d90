"""The simulation layer: :func:`simulate` (one run of the model under a controller), its two
integrators (the SciPy reference and the compiled fixed-step RK4), the controller protocol and the
:class:`Trajectory` it returns (see ``docs/simulation.md``)."""

from sc_gym.simulation.simulate import PlantState, Trajectory, simulate

__all__ = ["PlantState", "Trajectory", "simulate"]
