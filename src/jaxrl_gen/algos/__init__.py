"""Training core and the algorithms that plug into it."""
