env: TORO/Balance-v1
algo: ppo
seed: 0
n_timesteps: 80000
policy: MlpPolicy
n_envs: 4
normalize: true
hyperparams:
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0
  policy_kwargs:
    log_std_init: -1.0
env_kwargs:
  obs_mode: state
