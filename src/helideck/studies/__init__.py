"""Layer 7: scenarios and studies (pure computations that return tables and data)."""
