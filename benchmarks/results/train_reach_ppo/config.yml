env: TORO/Reach-v0
algo: ppo
seed: 0
n_timesteps: 300000
policy: MlpPolicy
hyperparams:
  n_steps: 1024
  batch_size: 256
  learning_rate: 0.0003
  gamma: 0.98
env_kwargs:
  obs_mode: state
