# config.yaml / config.json as runs.write_config wrote them before options were declared once
# (overlap_jax 07bab3c): one case per run, with the overrides it was loaded from.
# tests/test_config.py checks today's code reads each back into the same Config.
- name: default
  overrides: []
  config_yaml:
    algo: bppo
    seeds: 4
    seed: 0
    env:
      name: cartpole
      backend: null
      episode_length: null
      reset_mode: null
    total_steps: 200000
    num_envs: 8
    num_steps: 32
    epochs: 20
    minibatches: 1
    network:
      policy_hidden:
      - 64
      - 64
      value_hidden:
      - 64
      - 64
      activation: tanh
      std_type: param
      init_std: 1.0
      squash: clip
      init: orthogonal
    normalize_obs: true
    obs_norm_update: after
    unroll_length: 0
    recompute_adv: false
    entropy: gaussian
    anneal_lr: true
    adaptive_beta: false
    eval_every: null
    eval_episodes: 10
    lr: 0.001
    clip_eps: 0.2
    beta: 0.0
    beta_target: 0.01
    ent_coef: 0.01
    vf_coef: 0.5
    gamma: 0.98
    gae_lambda: 0.8
    max_grad_norm: 0.5
    reward_scale: 1.0
    adam_eps: 1.0e-05
    run_dir: null
    runs_root: runs
    updates_per_chunk: null
    progress: true
    checkpoint_every: null
    keep_checkpoints: 3
    resume: null
    overwrite: false
    logger: csv
    memory_limit_mb: null
  config_json:
    static:
      env: cartpole
      algo: bppo
      env_backend: null
      episode_length: null
      reset_mode: null
      num_envs: 8
      num_steps: 32
      epochs: 20
      minibatches: 1
      total_steps: 200000
      policy_hidden:
      - 64
      - 64
      value_hidden:
      - 64
      - 64
      activation: tanh
      std_type: param
      init_std: 1.0
      squash: clip
      init: orthogonal
      normalize_obs: true
      obs_norm_update: after
      unroll_length: 0
      recompute_adv: false
      entropy: gaussian
      anneal_lr: true
      adaptive_beta: false
      eval_every: null
      eval_episodes: 10
    hyper:
      lr: 0.001
      clip_eps: 0.2
      beta: 0.0
      beta_target: 0.01
      ent_coef: 0.01
      vf_coef: 0.5
      gamma: 0.98
      gae_lambda: 0.8
      max_grad_norm: 0.5
      reward_scale: 1.0
      adam_eps: 1.0e-05
    seeds: 4
    seed: 0
    run_dir: null
    updates_per_chunk: null
    checkpoint_every: null
    keep_checkpoints: 3
    sweep: {}
    static_sweep: {}
    program: {}
    algo_hyper: {}
    logger: csv
    yaml:
      algo: bppo
      seeds: 4
      seed: 0
      env:
        name: cartpole
        backend: null
        episode_length: null
        reset_mode: null
      total_steps: 200000
      num_envs: 8
      num_steps: 32
      epochs: 20
      minibatches: 1
      network:
        policy_hidden:
        - 64
        - 64
        value_hidden:
        - 64
        - 64
        activation: tanh
        std_type: param
        init_std: 1.0
        squash: clip
        init: orthogonal
      normalize_obs: true
      obs_norm_update: after
      unroll_length: 0
      recompute_adv: false
      entropy: gaussian
      anneal_lr: true
      adaptive_beta: false
      eval_every: null
      eval_episodes: 10
      lr: 0.001
      clip_eps: 0.2
      beta: 0.0
      beta_target: 0.01
      ent_coef: 0.01
      vf_coef: 0.5
      gamma: 0.98
      gae_lambda: 0.8
      max_grad_norm: 0.5
      reward_scale: 1.0
      adam_eps: 1.0e-05
      run_dir: null
      runs_root: runs
      updates_per_chunk: null
      progress: true
      checkpoint_every: null
      keep_checkpoints: 3
      resume: null
      overwrite: false
      logger: csv
      memory_limit_mb: null
- name: traced_sweep
  overrides:
  - sweep.lr=[1e-3,3e-4]
  config_yaml:
    algo: bppo
    seeds: 4
    seed: 0
    env:
      name: cartpole
      backend: null
      episode_length: null
      reset_mode: null
    total_steps: 200000
    num_envs: 8
    num_steps: 32
    epochs: 20
    minibatches: 1
    network:
      policy_hidden:
      - 64
      - 64
      value_hidden:
      - 64
      - 64
      activation: tanh
      std_type: param
      init_std: 1.0
      squash: clip
      init: orthogonal
    normalize_obs: true
    obs_norm_update: after
    unroll_length: 0
    recompute_adv: false
    entropy: gaussian
    anneal_lr: true
    adaptive_beta: false
    eval_every: null
    eval_episodes: 10
    lr: 0.001
    clip_eps: 0.2
    beta: 0.0
    beta_target: 0.01
    ent_coef: 0.01
    vf_coef: 0.5
    gamma: 0.98
    gae_lambda: 0.8
    max_grad_norm: 0.5
    reward_scale: 1.0
    adam_eps: 1.0e-05
    run_dir: null
    runs_root: runs
    updates_per_chunk: null
    progress: true
    checkpoint_every: null
    keep_checkpoints: 3
    resume: null
    overwrite: false
    logger: csv
    memory_limit_mb: null
    sweep:
      lr:
      - 0.001
      - 0.0003
  config_json:
    static:
      env: cartpole
      algo: bppo
      env_backend: null
      episode_length: null
      reset_mode: null
      num_envs: 8
      num_steps: 32
      epochs: 20
      minibatches: 1
      total_steps: 200000
      policy_hidden:
      - 64
      - 64
      value_hidden:
      - 64
      - 64
      activation: tanh
      std_type: param
      init_std: 1.0
      squash: clip
      init: orthogonal
      normalize_obs: true
      obs_norm_update: after
      unroll_length: 0
      recompute_adv: false
      entropy: gaussian
      anneal_lr: true
      adaptive_beta: false
      eval_every: null
      eval_episodes: 10
    hyper:
      lr: 0.001
      clip_eps: 0.2
      beta: 0.0
      beta_target: 0.01
      ent_coef: 0.01
      vf_coef: 0.5
      gamma: 0.98
      gae_lambda: 0.8
      max_grad_norm: 0.5
      reward_scale: 1.0
      adam_eps: 1.0e-05
    seeds: 4
    seed: 0
    run_dir: null
    updates_per_chunk: null
    checkpoint_every: null
    keep_checkpoints: 3
    sweep:
      lr:
      - 0.001
      - 0.0003
    static_sweep: {}
    program: {}
    algo_hyper: {}
    logger: csv
    yaml:
      algo: bppo
      seeds: 4
      seed: 0
      env:
        name: cartpole
        backend: null
        episode_length: null
        reset_mode: null
      total_steps: 200000
      num_envs: 8
      num_steps: 32
      epochs: 20
      minibatches: 1
      network:
        policy_hidden:
        - 64
        - 64
        value_hidden:
        - 64
        - 64
        activation: tanh
        std_type: param
        init_std: 1.0
        squash: clip
        init: orthogonal
      normalize_obs: true
      obs_norm_update: after
      unroll_length: 0
      recompute_adv: false
      entropy: gaussian
      anneal_lr: true
      adaptive_beta: false
      eval_every: null
      eval_episodes: 10
      lr: 0.001
      clip_eps: 0.2
      beta: 0.0
      beta_target: 0.01
      ent_coef: 0.01
      vf_coef: 0.5
      gamma: 0.98
      gae_lambda: 0.8
      max_grad_norm: 0.5
      reward_scale: 1.0
      adam_eps: 1.0e-05
      run_dir: null
      runs_root: runs
      updates_per_chunk: null
      progress: true
      checkpoint_every: null
      keep_checkpoints: 3
      resume: null
      overwrite: false
      logger: csv
      memory_limit_mb: null
      sweep:
        lr:
        - 0.001
        - 0.0003
- name: tensorboard_brax
  overrides:
  - logger=tensorboard
  - conventions=brax
  - network.squash=tanh
  - entropy=tanh_sample
  - seeds=2
  - eval_every=0
  - num_steps=40
  config_yaml:
    algo: bppo
    seeds: 2
    seed: 0
    env:
      name: cartpole
      backend: null
      episode_length: null
      reset_mode: null
    total_steps: 200000
    num_envs: 8
    num_steps: 40
    epochs: 20
    minibatches: 1
    network:
      policy_hidden:
      - 64
      - 64
      value_hidden:
      - 64
      - 64
      activation: tanh
      std_type: param
      init_std: 1.0
      squash: tanh
      init: lecun_uniform
    normalize_obs: true
    obs_norm_update: before
    unroll_length: 10
    recompute_adv: true
    entropy: tanh_sample
    anneal_lr: true
    adaptive_beta: false
    eval_every: 0
    eval_episodes: 10
    lr: 0.001
    clip_eps: 0.2
    beta: 0.0
    beta_target: 0.01
    ent_coef: 0.01
    vf_coef: 0.5
    gamma: 0.98
    gae_lambda: 0.8
    max_grad_norm: 0.5
    reward_scale: 1.0
    adam_eps: 1.0e-08
    run_dir: null
    runs_root: runs
    updates_per_chunk: null
    progress: true
    checkpoint_every: null
    keep_checkpoints: 3
    resume: null
    overwrite: false
    logger: tensorboard
    memory_limit_mb: null
  config_json:
    static:
      env: cartpole
      algo: bppo
      env_backend: null
      episode_length: null
      reset_mode: null
      num_envs: 8
      num_steps: 40
      epochs: 20
      minibatches: 1
      total_steps: 200000
      policy_hidden:
      - 64
      - 64
      value_hidden:
      - 64
      - 64
      activation: tanh
      std_type: param
      init_std: 1.0
      squash: tanh
      init: lecun_uniform
      normalize_obs: true
      obs_norm_update: before
      unroll_length: 10
      recompute_adv: true
      entropy: tanh_sample
      anneal_lr: true
      adaptive_beta: false
      eval_every: 0
      eval_episodes: 10
    hyper:
      lr: 0.001
      clip_eps: 0.2
      beta: 0.0
      beta_target: 0.01
      ent_coef: 0.01
      vf_coef: 0.5
      gamma: 0.98
      gae_lambda: 0.8
      max_grad_norm: 0.5
      reward_scale: 1.0
      adam_eps: 1.0e-08
    seeds: 2
    seed: 0
    run_dir: null
    updates_per_chunk: null
    checkpoint_every: null
    keep_checkpoints: 3
    sweep: {}
    static_sweep: {}
    program: {}
    algo_hyper: {}
    logger: tensorboard
    yaml:
      algo: bppo
      seeds: 2
      seed: 0
      env:
        name: cartpole
        backend: null
        episode_length: null
        reset_mode: null
      total_steps: 200000
      num_envs: 8
      num_steps: 40
      epochs: 20
      minibatches: 1
      network:
        policy_hidden:
        - 64
        - 64
        value_hidden:
        - 64
        - 64
        activation: tanh
        std_type: param
        init_std: 1.0
        squash: tanh
        init: lecun_uniform
      normalize_obs: true
      obs_norm_update: before
      unroll_length: 10
      recompute_adv: true
      entropy: tanh_sample
      anneal_lr: true
      adaptive_beta: false
      eval_every: 0
      eval_episodes: 10
      lr: 0.001
      clip_eps: 0.2
      beta: 0.0
      beta_target: 0.01
      ent_coef: 0.01
      vf_coef: 0.5
      gamma: 0.98
      gae_lambda: 0.8
      max_grad_norm: 0.5
      reward_scale: 1.0
      adam_eps: 1.0e-08
      run_dir: null
      runs_root: runs
      updates_per_chunk: null
      progress: true
      checkpoint_every: null
      keep_checkpoints: 3
      resume: null
      overwrite: false
      logger: tensorboard
      memory_limit_mb: null
- name: static_sweep
  overrides: &id001
  - seeds=2
  - sweep.num_envs=[4,8]
  config_yaml:
    algo: bppo
    seeds: 2
    seed: 0
    env:
      name: cartpole
      backend: null
      episode_length: null
      reset_mode: null
    total_steps: 200000
    num_envs: 8
    num_steps: 32
    epochs: 20
    minibatches: 1
    network:
      policy_hidden:
      - 64
      - 64
      value_hidden:
      - 64
      - 64
      activation: tanh
      std_type: param
      init_std: 1.0
      squash: clip
      init: orthogonal
    normalize_obs: true
    obs_norm_update: after
    unroll_length: 0
    recompute_adv: false
    entropy: gaussian
    anneal_lr: true
    adaptive_beta: false
    eval_every: null
    eval_episodes: 10
    lr: 0.001
    clip_eps: 0.2
    beta: 0.0
    beta_target: 0.01
    ent_coef: 0.01
    vf_coef: 0.5
    gamma: 0.98
    gae_lambda: 0.8
    max_grad_norm: 0.5
    reward_scale: 1.0
    adam_eps: 1.0e-05
    run_dir: null
    runs_root: runs
    updates_per_chunk: null
    progress: true
    checkpoint_every: null
    keep_checkpoints: 3
    resume: null
    overwrite: false
    logger: csv
    memory_limit_mb: null
    sweep:
      num_envs:
      - 4
      - 8
    overrides:
    - seeds=2
  config_json:
    static:
      env: cartpole
      algo: bppo
      env_backend: null
      episode_length: null
      reset_mode: null
      num_envs: 8
      num_steps: 32
      epochs: 20
      minibatches: 1
      total_steps: 200000
      policy_hidden:
      - 64
      - 64
      value_hidden:
      - 64
      - 64
      activation: tanh
      std_type: param
      init_std: 1.0
      squash: clip
      init: orthogonal
      normalize_obs: true
      obs_norm_update: after
      unroll_length: 0
      recompute_adv: false
      entropy: gaussian
      anneal_lr: true
      adaptive_beta: false
      eval_every: null
      eval_episodes: 10
    hyper:
      lr: 0.001
      clip_eps: 0.2
      beta: 0.0
      beta_target: 0.01
      ent_coef: 0.01
      vf_coef: 0.5
      gamma: 0.98
      gae_lambda: 0.8
      max_grad_norm: 0.5
      reward_scale: 1.0
      adam_eps: 1.0e-05
    seeds: 2
    seed: 0
    run_dir: null
    updates_per_chunk: null
    checkpoint_every: null
    keep_checkpoints: 3
    sweep: {}
    static_sweep:
      num_envs:
      - 4
      - 8
    program: {}
    algo_hyper: {}
    logger: csv
    yaml:
      algo: bppo
      seeds: 2
      seed: 0
      env:
        name: cartpole
        backend: null
        episode_length: null
        reset_mode: null
      total_steps: 200000
      num_envs: 8
      num_steps: 32
      epochs: 20
      minibatches: 1
      network:
        policy_hidden:
        - 64
        - 64
        value_hidden:
        - 64
        - 64
        activation: tanh
        std_type: param
        init_std: 1.0
        squash: clip
        init: orthogonal
      normalize_obs: true
      obs_norm_update: after
      unroll_length: 0
      recompute_adv: false
      entropy: gaussian
      anneal_lr: true
      adaptive_beta: false
      eval_every: null
      eval_episodes: 10
      lr: 0.001
      clip_eps: 0.2
      beta: 0.0
      beta_target: 0.01
      ent_coef: 0.01
      vf_coef: 0.5
      gamma: 0.98
      gae_lambda: 0.8
      max_grad_norm: 0.5
      reward_scale: 1.0
      adam_eps: 1.0e-05
      run_dir: null
      runs_root: runs
      updates_per_chunk: null
      progress: true
      checkpoint_every: null
      keep_checkpoints: 3
      resume: null
      overwrite: false
      logger: csv
      memory_limit_mb: null
      sweep:
        num_envs:
        - 4
        - 8
      overrides:
      - seeds=2
- name: static_sweep_program_1
  overrides: *id001
  program_index: 1
  config_yaml:
    algo: bppo
    seeds: 2
    seed: 0
    env:
      name: cartpole
      backend: null
      episode_length: null
      reset_mode: null
    total_steps: 200000
    num_envs: 8
    num_steps: 32
    epochs: 20
    minibatches: 1
    network:
      policy_hidden:
      - 64
      - 64
      value_hidden:
      - 64
      - 64
      activation: tanh
      std_type: param
      init_std: 1.0
      squash: clip
      init: orthogonal
    normalize_obs: true
    obs_norm_update: after
    unroll_length: 0
    recompute_adv: false
    entropy: gaussian
    anneal_lr: true
    adaptive_beta: false
    eval_every: null
    eval_episodes: 10
    lr: 0.001
    clip_eps: 0.2
    beta: 0.0
    beta_target: 0.01
    ent_coef: 0.01
    vf_coef: 0.5
    gamma: 0.98
    gae_lambda: 0.8
    max_grad_norm: 0.5
    reward_scale: 1.0
    adam_eps: 1.0e-05
    run_dir: null
    runs_root: runs
    updates_per_chunk: null
    progress: true
    checkpoint_every: null
    keep_checkpoints: 3
    resume: null
    overwrite: false
    logger: csv
    memory_limit_mb: null
  config_json:
    static:
      env: cartpole
      algo: bppo
      env_backend: null
      episode_length: null
      reset_mode: null
      num_envs: 8
      num_steps: 32
      epochs: 20
      minibatches: 1
      total_steps: 200000
      policy_hidden:
      - 64
      - 64
      value_hidden:
      - 64
      - 64
      activation: tanh
      std_type: param
      init_std: 1.0
      squash: clip
      init: orthogonal
      normalize_obs: true
      obs_norm_update: after
      unroll_length: 0
      recompute_adv: false
      entropy: gaussian
      anneal_lr: true
      adaptive_beta: false
      eval_every: null
      eval_episodes: 10
    hyper:
      lr: 0.001
      clip_eps: 0.2
      beta: 0.0
      beta_target: 0.01
      ent_coef: 0.01
      vf_coef: 0.5
      gamma: 0.98
      gae_lambda: 0.8
      max_grad_norm: 0.5
      reward_scale: 1.0
      adam_eps: 1.0e-05
    seeds: 2
    seed: 0
    run_dir: null
    updates_per_chunk: null
    checkpoint_every: null
    keep_checkpoints: 3
    sweep: {}
    static_sweep: {}
    program:
      num_envs: 8
    algo_hyper: {}
    logger: csv
    yaml:
      algo: bppo
      seeds: 2
      seed: 0
      env:
        name: cartpole
        backend: null
        episode_length: null
        reset_mode: null
      total_steps: 200000
      num_envs: 8
      num_steps: 32
      epochs: 20
      minibatches: 1
      network:
        policy_hidden:
        - 64
        - 64
        value_hidden:
        - 64
        - 64
        activation: tanh
        std_type: param
        init_std: 1.0
        squash: clip
        init: orthogonal
      normalize_obs: true
      obs_norm_update: after
      unroll_length: 0
      recompute_adv: false
      entropy: gaussian
      anneal_lr: true
      adaptive_beta: false
      eval_every: null
      eval_episodes: 10
      lr: 0.001
      clip_eps: 0.2
      beta: 0.0
      beta_target: 0.01
      ent_coef: 0.01
      vf_coef: 0.5
      gamma: 0.98
      gae_lambda: 0.8
      max_grad_norm: 0.5
      reward_scale: 1.0
      adam_eps: 1.0e-05
      run_dir: null
      runs_root: runs
      updates_per_chunk: null
      progress: true
      checkpoint_every: null
      keep_checkpoints: 3
      resume: null
      overwrite: false
      logger: csv
      memory_limit_mb: null
- name: multi_algo
  overrides:
  - sweep.algo=[ppo,bppo]
  - algo_hyper.bppo.clip_eps=0.3
  config_yaml:
    algo: ppo+bppo
    seeds: 4
    seed: 0
    env:
      name: cartpole
      backend: null
      episode_length: null
      reset_mode: null
    total_steps: 200000
    num_envs: 8
    num_steps: 32
    epochs: 20
    minibatches: 1
    network:
      policy_hidden:
      - 64
      - 64
      value_hidden:
      - 64
      - 64
      activation: tanh
      std_type: param
      init_std: 1.0
      squash: clip
      init: orthogonal
    normalize_obs: true
    obs_norm_update: after
    unroll_length: 0
    recompute_adv: false
    entropy: gaussian
    anneal_lr: true
    adaptive_beta: false
    eval_every: null
    eval_episodes: 10
    lr: 0.001
    clip_eps: 0.2
    beta: 0.0
    beta_target: 0.01
    ent_coef: 0.01
    vf_coef: 0.5
    gamma: 0.98
    gae_lambda: 0.8
    max_grad_norm: 0.5
    reward_scale: 1.0
    adam_eps: 1.0e-05
    run_dir: null
    runs_root: runs
    updates_per_chunk: null
    progress: true
    checkpoint_every: null
    keep_checkpoints: 3
    resume: null
    overwrite: false
    logger: csv
    memory_limit_mb: null
    algo_hyper:
      ppo:
        lr: 0.001
        clip_eps: 0.2
        beta: 0.0
        beta_target: 0.01
        ent_coef: 0.01
        vf_coef: 0.5
        gamma: 0.98
        gae_lambda: 0.8
        max_grad_norm: 0.5
        reward_scale: 1.0
        adam_eps: 1.0e-05
      bppo:
        lr: 0.001
        clip_eps: 0.3
        beta: 0.0
        beta_target: 0.01
        ent_coef: 0.01
        vf_coef: 0.5
        gamma: 0.98
        gae_lambda: 0.8
        max_grad_norm: 0.5
        reward_scale: 1.0
        adam_eps: 1.0e-05
    sweep:
      algo:
      - ppo
      - bppo
  config_json:
    static:
      env: cartpole
      algo: ppo+bppo
      env_backend: null
      episode_length: null
      reset_mode: null
      num_envs: 8
      num_steps: 32
      epochs: 20
      minibatches: 1
      total_steps: 200000
      policy_hidden:
      - 64
      - 64
      value_hidden:
      - 64
      - 64
      activation: tanh
      std_type: param
      init_std: 1.0
      squash: clip
      init: orthogonal
      normalize_obs: true
      obs_norm_update: after
      unroll_length: 0
      recompute_adv: false
      entropy: gaussian
      anneal_lr: true
      adaptive_beta: false
      eval_every: null
      eval_episodes: 10
    hyper:
      lr: 0.001
      clip_eps: 0.2
      beta: 0.0
      beta_target: 0.01
      ent_coef: 0.01
      vf_coef: 0.5
      gamma: 0.98
      gae_lambda: 0.8
      max_grad_norm: 0.5
      reward_scale: 1.0
      adam_eps: 1.0e-05
    seeds: 4
    seed: 0
    run_dir: null
    updates_per_chunk: null
    checkpoint_every: null
    keep_checkpoints: 3
    sweep:
      algo:
      - ppo
      - bppo
    static_sweep: {}
    program: {}
    algo_hyper:
      ppo:
        lr: 0.001
        clip_eps: 0.2
        beta: 0.0
        beta_target: 0.01
        ent_coef: 0.01
        vf_coef: 0.5
        gamma: 0.98
        gae_lambda: 0.8
        max_grad_norm: 0.5
        reward_scale: 1.0
        adam_eps: 1.0e-05
      bppo:
        lr: 0.001
        clip_eps: 0.3
        beta: 0.0
        beta_target: 0.01
        ent_coef: 0.01
        vf_coef: 0.5
        gamma: 0.98
        gae_lambda: 0.8
        max_grad_norm: 0.5
        reward_scale: 1.0
        adam_eps: 1.0e-05
    logger: csv
    yaml:
      algo: ppo+bppo
      seeds: 4
      seed: 0
      env:
        name: cartpole
        backend: null
        episode_length: null
        reset_mode: null
      total_steps: 200000
      num_envs: 8
      num_steps: 32
      epochs: 20
      minibatches: 1
      network:
        policy_hidden:
        - 64
        - 64
        value_hidden:
        - 64
        - 64
        activation: tanh
        std_type: param
        init_std: 1.0
        squash: clip
        init: orthogonal
      normalize_obs: true
      obs_norm_update: after
      unroll_length: 0
      recompute_adv: false
      entropy: gaussian
      anneal_lr: true
      adaptive_beta: false
      eval_every: null
      eval_episodes: 10
      lr: 0.001
      clip_eps: 0.2
      beta: 0.0
      beta_target: 0.01
      ent_coef: 0.01
      vf_coef: 0.5
      gamma: 0.98
      gae_lambda: 0.8
      max_grad_norm: 0.5
      reward_scale: 1.0
      adam_eps: 1.0e-05
      run_dir: null
      runs_root: runs
      updates_per_chunk: null
      progress: true
      checkpoint_every: null
      keep_checkpoints: 3
      resume: null
      overwrite: false
      logger: csv
      memory_limit_mb: null
      algo_hyper:
        ppo:
          lr: 0.001
          clip_eps: 0.2
          beta: 0.0
          beta_target: 0.01
          ent_coef: 0.01
          vf_coef: 0.5
          gamma: 0.98
          gae_lambda: 0.8
          max_grad_norm: 0.5
          reward_scale: 1.0
          adam_eps: 1.0e-05
        bppo:
          lr: 0.001
          clip_eps: 0.3
          beta: 0.0
          beta_target: 0.01
          ent_coef: 0.01
          vf_coef: 0.5
          gamma: 0.98
          gae_lambda: 0.8
          max_grad_norm: 0.5
          reward_scale: 1.0
          adam_eps: 1.0e-05
      sweep:
        algo:
        - ppo
        - bppo
