"""Layer 6: plants (reduced, rigid-body, decoupled; later MuJoCo) and the closed-loop engine."""
