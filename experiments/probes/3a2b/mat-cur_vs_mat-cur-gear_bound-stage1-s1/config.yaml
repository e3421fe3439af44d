experiment: laptop
seed: 1
profile: authors
device: cpu
run_dir: /work/probe/gear-s1
runs_root: runs
resume: null
scenario:
  name: null
  num_ants: 3
  num_bugs: 2
teams:
  ants:
    arch: mat
    reward: composite
    curriculum: true
    frozen: false
    init_from: null
    lr: null
    mat:
      d_model: 64
      n_heads: 1
      n_blocks: 1
      d_ff: 64
      std_init: 1.0
    mlp:
      hidden:
      - 256
      - 128
      - 64
      centralised_critic: false
      std_init: 1.0
      activation: elu
      shared_trunk: true
  bugs:
    arch: mat
    reward: composite
    curriculum: true
    frozen: false
    init_from: null
    lr: null
    mat:
      d_model: 64
      n_heads: 1
      n_blocks: 1
      d_ff: 64
      std_init: 1.0
    mlp:
      hidden:
      - 256
      - 128
      - 64
      centralised_critic: false
      std_init: 1.0
      activation: elu
      shared_trunk: true
algo:
  name: ppo
  lr: 0.0003
  gamma: 0.99
  lmbda: 0.95
  clip_epsilon: 0.2
  entropy_coeff: 0.0
  critic_coeff: 2.0
  max_grad_norm: 1.0
  horizon: 64
  mini_epochs: 4
  minibatch_size: 1024
  kl_threshold: 0.008
  lr_schedule: adaptive
  lr_min: 1.0e-06
  lr_max: 0.01
  normalize_advantage: true
  value_norm: true
  clip_value: true
  loss_critic_type: l2
  reward_scale: 1.0
collector:
  num_envs: 64
  num_workers: 1
curriculum:
  name: two_stage
  stage1_fraction: 1.0
  reset_optimizer: true
train:
  epochs: 200
  checkpoint_every: 25
  torch_threads: 1
  update_threads: 2
  max_physics_reset_fraction: 0.5
eval:
  episodes: 16
  num_envs: 16
  every: 0
  video: false
  formation: true
logger:
  csv: true
  wandb: false
  wandb_mode: offline
  project: eama
  progress_bar: false
  print_every: 50
study:
  name: null
  root: studies/laptop
  title: ''
  opponent: ''
  conditions: {}
  parts: []
env:
  ant:
    max_torque: 15.0
  bug:
    max_torque: 15.0
