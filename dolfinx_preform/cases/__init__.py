"""Cases: the pieces below assembled into runs (bias extension; the drape later)."""
