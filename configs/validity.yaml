# Validity monitor thresholds (docs/fidelity.md), read by sc_gym.fidelity. Dimensionless ratios.
# A run (Trajectory, env episode, paper figure) whose maximum exceeds a threshold gets a warning.
axial_load_ratio: 0.5     # largest compressive axial force along the rod / Euler load P_cr = pi^2 EI / l^2
deflection_ratio: 0.05    # ||G|| / l: rod deflection relative to its length (linear rod theory)
