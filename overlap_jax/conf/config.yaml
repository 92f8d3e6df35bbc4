# overlap_jax defaults. Every key is overridable on the command line as key=value.
# env/<name>.yaml and algo/<name>.yaml override these top-level keys (package _global_), and
# conventions/<name>.yaml (default | brax) overrides both.
defaults:
  - _self_
  - env: cartpole
  - algo: bppo
  - conventions: default

algo: bppo            # set by algo/<name>.yaml; static: selects the surrogate
seeds: 4              # independent seeds, vmapped in one compiled program
seed: 0               # seeds use PRNGKey(seed), ..., PRNGKey(seed + seeds - 1)

env:
  name: cartpole
  backend: null       # brax: mjx|generalized|positional|spring; playground impl: jax|warp
  episode_length: null  # time limit (truncation); null = the env's own
  reset_mode: null    # fresh|cached; null = the source's default
  workers: 0          # host envs: worker processes stepping them (envpool: its threads, 0 = its default)
  distribution_mode: null  # procgen: easy|hard|extreme|memory|exploration; null = easy
  num_levels: null    # procgen: training levels (0 = unlimited); null = 200
  start_level: null   # procgen: the first training level; null = 0

# batch layout and budget (static: they set shapes)
total_steps: 500000
num_envs: 4
num_steps: 128        # rollout length T per env per update
epochs: 4
minibatches: 4

network:
  policy_hidden: [64, 64]
  value_hidden: [64, 64]
  activation: tanh    # tanh|relu|silu|elu
  std_type: param     # param: state-independent log-std; state: softplus head
  init_std: 1.0
  squash: clip        # continuous actions: tanh (pre-squash sample stored) | clip
  init: orthogonal    # orthogonal | lecun_uniform (every layer, as brax.training)
  frame_pool: 1       # image frames: average-pool k x k blocks before the CNN (64x64 -> 64/k a side); 1: none
  torso: null         # mlp | impala | nature | small (CNNs: actor and critic each their own); null = mlp for vectors, small for frames < 32 a side, else impala
  core: none          # none | gru | lstm: a recurrent core between the torso and the heads (actor and critic each their own; docs/recurrent.md)
  core_size: 128      # recurrent core: units of its dense layer and of its state

normalize_obs: true   # running mean/std normalisation of vector observations (frames never: scaled in the network)
obs_norm_update: after  # after: train on the rollout's normalisation | before: absorb the batch first (brax)
unroll_length: 0      # GAE segment length (0: the whole rollout; brax: 10)
recompute_adv: false  # true: GAE per minibatch with the current critic over whole segments (brax)
sequence_length: 0    # recurrent core: steps per training sequence (divides num_steps; 0 = the whole rollout)
update_rows: auto     # SGD gradients over the vmapped rows: vmap | map (one row after another: ungrouped convs) | auto (map for the impala CNN on a GPU)
truncation: bootstrap # truncated episodes in GAE: bootstrap from V(final obs) | terminate (as PureJaxRL)
entropy: gaussian     # entropy bonus: gaussian (exact, pre-squash) | tanh_sample (of tanh(u), one sample: brax)
anneal_lr: true       # linear decay of lr to 0 over the run
adaptive_beta: false  # double / halve beta when the penalty is above 1.5x / below 1/1.5 of beta_target
cg_iters: 10          # trpo / btrpo_natural: conjugate-gradient iterations of the natural step
line_search_steps: 10 # trpo / btrpo_natural: step sizes tried (the full step, then halved each time) before keeping the old policy
# evaluation episodes inside the compiled program (separate envs; training is unaffected)
eval_every: null      # updates between evaluations; null = about 10 per run; 0 = none
eval_episodes: 10     # per seed, each with the deterministic (mode) and the stochastic policy

# traced hyperparameters (vmappable)
lr: 2.5e-4
clip_eps: 0.2
beta: 0.0
beta_target: 0.01
beta_min: 1.0e-6      # adaptive_beta keeps beta in [beta_min, beta_max]
beta_max: 1.0e+6
max_kl: 0.01          # trpo: mean KL(old || new) after the step
max_h2: 0.0025        # btrpo_natural: H^2 = 1 - BC after the step (~ KL / 4 locally), in (0, 1)
cg_damping: 0.1       # trpo / btrpo_natural: damping of the Fisher in conjugate gradient
ent_coef: 0.0
vf_coef: 0.5
vf_clip: 0.0          # value clipping (PureJaxRL, CleanRL): max of the errors of V and of the clipped V; 0 = off
gamma: 0.99
gae_lambda: 0.95
max_grad_norm: 0.5
reward_scale: 1.0
adam_eps: 1.0e-5

# host side
run_dir: null         # default: <runs_root>/<env>-<algo>-<timestamp>
runs_root: runs
updates_per_chunk: null  # updates per compiled call between progress reports; null = ~20 reports
progress: true
# checkpoints (RUN_DIR/checkpoints/, orbax) and resuming
checkpoint_every: null  # updates between checkpoints (rounded up to chunk ends); null = ~10 per run; always at the end
keep_checkpoints: 3     # newest checkpoints kept
resume: null            # RUN_DIR: continue that run from its latest checkpoint (python -m overlap_jax.train resume=RUN_DIR)
overwrite: false        # true: replace an existing run directory's results (only after the new config validated)
logger: csv           # csv|tensorboard|wandb or a list, e.g. [csv,wandb]; csv is always written (tensorboard: RUN_DIR/tb/seed_<k>/)
wandb_project: null   # logger=wandb: the W&B project; null = W&B's default
wandb_group: null     # logger=wandb: the W&B run group; null = none
memory_limit_mb: null # sweeps: memory to plan rows against; null = the device's (GPU) / available RAM (CPU)

# Sweeps are given as sweep.<key>=[v1,v2,...] on the command line (see README, "Sweeps"):
# hyperparameter keys are vmapped in one program, shape-changing keys loop over programs.
