"""Primitive shape fitting from point clouds (paper Sec. III-A)."""
