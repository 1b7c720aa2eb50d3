env: TORO/Reach-v4
algo: ppo
seed: 2
n_timesteps: 1000000
policy: MlpPolicy
n_envs: 4
normalize: true
hyperparams:
  n_steps: 128
  batch_size: 128
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.95
  gae_lambda: 0.9
  ent_coef: 0.0
env_kwargs:
  obs_mode: state
