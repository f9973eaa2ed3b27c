"""Linear Quadratic Tracking (thesis 2.2): systems, batch, dynamic programming, QP."""
