"""Data only: the TORO model, scenes and prebuilt maps (installed as ``toro_assets``)."""
