"""Explicit, versioned registration of the environment ids (DESIGN.md "Names other code relies on")."""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

#: id -> (entry point, max_episode_steps, kwargs of the version).
ENV_IDS = {
    "TORO/Balance-v0": ("toro_envs.envs:BalanceEnv", 500, {}),
    "TORO/Reach-v0": ("toro_envs.envs:ReachEnv", 150, {}),
    "TORO/Reach-v1": ("toro_envs.envs:ReachEnv", 100,
                      {"start": "ready", "goal_error_obs": True, "target_leash": 0.05, "w_rot": 0.5}),
    "TORO/Reach-v2": ("toro_envs.envs:ReachEnv", 100,
                      {"start": "ready", "goal_error_obs": True, "target_leash": 0.05, "w_rot": 0.5,
                       "goal_yaw": (0.0, 0.6), "target_error_obs": True}),
    "TORO/Reach-v3": ("toro_envs.envs:ReachEnv", 100,  # v2 with a steeper orientation reward
                      {"start": "ready", "goal_error_obs": True, "target_leash": 0.05, "w_rot": 1.0,
                       "goal_yaw": (0.0, 0.6), "target_error_obs": True, "rot_scale": 0.2}),
    "TORO/Reach-v4": ("toro_envs.envs:ReachEnv", 100,  # v3 with goals that keep the forearm off the torso
                      {"start": "ready", "goal_error_obs": True, "target_leash": 0.05, "w_rot": 1.0,
                       "goal_yaw": (0.0, 0.6), "target_error_obs": True, "rot_scale": 0.2,
                       "goal_zone": ((0.30, 0.45), (-0.30, -0.15))}),
    "TORO/Grasp-v0": ("toro_envs.envs:GraspEnv", 500, {}),
    "TORO/GraspReposition-v0": ("toro_envs.envs:GraspRepositionEnv", 1000, {}),
    "TORO/GraspReposition-v1": ("toro_envs.envs:GraspRepositionEnv", 3000, {"locomotion": "walk"}),
    "TORO/GraspClutter-v0": ("toro_envs.envs:GraspClutterEnv", 1000, {}),
    "TORO/GraspClutter-v1": ("toro_envs.envs:GraspClutterEnv", 3000, {"locomotion": "walk"}),  # v0, walking
    "TORO/ApproachGrasp-v0": ("toro_envs.envs:ApproachGraspEnv", 5000, {}),
    "TORO/Balance-v1": ("toro_envs.envs:BalanceEnv", 500, {"push_impulse": (15.0, 30.0)}),  # pushes near the limit
}

#: Ids whose env lives in ``expert`` (its episodes are the expert's decisions): registered by a
#: string entry point that Gymnasium imports only at ``gymnasium.make``, so that ``toro_envs``
#: never imports ``expert`` (DESIGN.md). Not in ``ENV_IDS``: they are not ``ToroEnv``s (no
#: ``obs_mode`` / ``action_mode``).
EXPERT_ENV_IDS = {
    "TORO/GraspWeights-v0": ("expert.weights_env:GraspWeightsEnv", None, {}),  # one step, ended by the env
}


def register_envs() -> None:
    """Registers every id once (``import toro_envs`` calls it)."""
    for env_id, (entry_point, steps, kwargs) in {**ENV_IDS, **EXPERT_ENV_IDS}.items():
        if env_id not in registry:
            register(id=env_id, entry_point=entry_point, max_episode_steps=steps, kwargs=kwargs)
