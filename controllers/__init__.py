"""Pure numerics for TORO's whole-body control: balancing controller, wrench QP, fingers.

This package never imports ``toro_envs`` or ``expert``: it takes a pinocchio model, frame names
and numbers as arguments (DESIGN.md, direction of imports).
"""
