# SAC hyperparameters keyed by env id (rl-baselines3-zoo style). Starting points, not tuned results.
TORO/Balance-v0:
  policy: MlpPolicy
  n_timesteps: 300000
  learning_rate: 3.0e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 5000
  env_kwargs: {}
TORO/Reach-v0:
  policy: MlpPolicy
  n_timesteps: 300000
  learning_rate: 3.0e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 5000
  env_kwargs: {}
TORO/Grasp-v0:
  policy: MlpPolicy
  n_timesteps: 1000000
  learning_rate: 3.0e-4
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 10000
  env_kwargs: {terminate_on_success: true}
TORO/GraspReposition-v0:
  policy: MlpPolicy
  n_timesteps: 1000000
  learning_rate: 3.0e-4
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 10000
  env_kwargs: {terminate_on_success: true}
TORO/GraspReposition-v1:  # as v0 (not tuned for walking yet)
  policy: MlpPolicy
  n_timesteps: 1000000
  learning_rate: 3.0e-4
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 10000
  env_kwargs: {terminate_on_success: true}
TORO/ApproachGrasp-v0:  # as GraspReposition-v1 (not tuned: the task is the expert's)
  policy: MlpPolicy
  n_timesteps: 1000000
  learning_rate: 3.0e-4
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 10000
  env_kwargs: {terminate_on_success: true}
TORO/Reach-v1:  # tuned for few env steps: the machine gives about 10-15 env steps/s (see README "Training")
  policy: MlpPolicy
  n_timesteps: 1000000
  normalize: true
  learning_rate: 1.0e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.95
  tau: 0.02
  env_kwargs: {}
TORO/Reach-v2:  # as Reach-v1
  policy: MlpPolicy
  n_timesteps: 1000000
  normalize: true
  learning_rate: 1.0e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.95
  tau: 0.02
  env_kwargs: {}
TORO/Reach-v3:  # as Reach-v2
  policy: MlpPolicy
  n_timesteps: 1000000
  normalize: true
  learning_rate: 1.0e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.95
  tau: 0.02
  env_kwargs: {}
TORO/Reach-v4:  # as Reach-v3 (the goals v4 keeps clear of the body; README "Training")
  policy: MlpPolicy
  n_timesteps: 1000000
  normalize: true
  learning_rate: 1.0e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.95
  tau: 0.02
  env_kwargs: {}
TORO/GraspClutter-v0:  # as GraspReposition-v0 (not tuned for the cluttered task)
  policy: MlpPolicy
  n_timesteps: 1000000
  learning_rate: 3.0e-4
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 10000
  env_kwargs: {terminate_on_success: true}
TORO/GraspClutter-v1:  # as GraspClutter-v0 (not tuned for walking)
  policy: MlpPolicy
  n_timesteps: 1000000
  learning_rate: 3.0e-4
  buffer_size: 1000000
  batch_size: 256
  learning_starts: 10000
  env_kwargs: {terminate_on_success: true}
TORO/Balance-v1:  # as Balance-v0 (the pushes near the limit; PPO's entry is the one trained)
  policy: MlpPolicy
  n_timesteps: 300000
  learning_rate: 3.0e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 5000
  env_kwargs: {}
