"""Layer 4: controllers, estimators (algebraic identification, ESO) and reference trajectories."""
