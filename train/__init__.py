"""Stable-Baselines3 training scripts on top of the toro-envs environments."""
