# PPO hyperparameters keyed by env id (rl-baselines3-zoo style). Starting points, not tuned
# results: no benchmark table comes from them yet.
TORO/Balance-v0:
  policy: MlpPolicy
  n_timesteps: 1000000
  n_steps: 1024
  batch_size: 256
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0
  env_kwargs: {}
TORO/Reach-v0:
  policy: MlpPolicy
  n_timesteps: 1000000
  n_steps: 1024
  batch_size: 256
  learning_rate: 3.0e-4
  gamma: 0.98
  env_kwargs: {}
TORO/Grasp-v0:
  policy: MlpPolicy
  n_timesteps: 3000000
  n_steps: 2048
  batch_size: 256
  learning_rate: 3.0e-4
  gamma: 0.99
  env_kwargs: {terminate_on_success: true}
TORO/GraspReposition-v0:
  policy: MlpPolicy
  n_timesteps: 5000000
  n_steps: 2048
  batch_size: 256
  learning_rate: 3.0e-4
  gamma: 0.99
  env_kwargs: {terminate_on_success: true}
TORO/GraspReposition-v1:  # as v0 (not tuned for walking yet)
  policy: MlpPolicy
  n_timesteps: 5000000
  n_steps: 2048
  batch_size: 256
  learning_rate: 3.0e-4
  gamma: 0.99
  env_kwargs: {terminate_on_success: true}
TORO/ApproachGrasp-v0:  # as GraspReposition-v1 (not tuned: the task is the expert's)
  policy: MlpPolicy
  n_timesteps: 5000000
  n_steps: 2048
  batch_size: 256
  learning_rate: 3.0e-4
  gamma: 0.99
  env_kwargs: {terminate_on_success: true}
TORO/Reach-v1:  # for short runs: the shared machine gives about 15 env steps/s (README "Training")
  policy: MlpPolicy
  n_timesteps: 1000000
  n_envs: 4
  normalize: true
  n_steps: 128
  batch_size: 128
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.95
  gae_lambda: 0.9
  ent_coef: 0.0
  env_kwargs: {}
TORO/Reach-v2:  # as Reach-v1 (the goals v2 changes; README "Training")
  policy: MlpPolicy
  n_timesteps: 1000000
  n_envs: 4
  normalize: true
  n_steps: 128
  batch_size: 128
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.95
  gae_lambda: 0.9
  ent_coef: 0.0
  env_kwargs: {}
TORO/Reach-v3:  # as Reach-v2 (the orientation reward v3 changes; README "Training")
  policy: MlpPolicy
  n_timesteps: 1000000
  n_envs: 4
  normalize: true
  n_steps: 128
  batch_size: 128
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.95
  gae_lambda: 0.9
  ent_coef: 0.0
  env_kwargs: {}
TORO/Reach-v4:  # as Reach-v3 (the goals v4 keeps clear of the body; README "Training")
  policy: MlpPolicy
  n_timesteps: 1000000
  n_envs: 4
  normalize: true
  n_steps: 128
  batch_size: 128
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.95
  gae_lambda: 0.9
  ent_coef: 0.0
  env_kwargs: {}
TORO/GraspClutter-v0:  # as GraspReposition-v0 (not tuned for the cluttered task)
  policy: MlpPolicy
  n_timesteps: 5000000
  n_steps: 2048
  batch_size: 256
  learning_rate: 3.0e-4
  gamma: 0.99
  env_kwargs: {terminate_on_success: true}
TORO/GraspClutter-v1:  # as GraspClutter-v0 (not tuned for walking)
  policy: MlpPolicy
  n_timesteps: 5000000
  n_steps: 2048
  batch_size: 256
  learning_rate: 3.0e-4
  gamma: 0.99
  env_kwargs: {terminate_on_success: true}
TORO/Balance-v1:  # pushes near the limit (README "Training"); sized for about 60k steps on one shared core
  policy: MlpPolicy
  n_timesteps: 1000000
  n_envs: 4
  normalize: true
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0
  policy_kwargs: {log_std_init: -1.0}
  env_kwargs: {}
