"""Reachability and capability maps (Porges et al. 2014): offline builder and fast queries.

This package never imports ``toro_envs`` or ``expert``.
"""
