# Reference returns for normalised scores: (return - min) / (max - min), per env.
#   min: a uniformly random policy, measured with this package's adapters and time limits by
#        `python experiments/random_scores.py ENV --episodes N` (seed 0; N below).
#   max: a cited reference (the env's largest possible return, or a published score).
# An env whose min or max is null is left out of the normalised aggregates (the report says so).
# Used by `python -m overlap_jax.report` (override with --reference FILE).
envs:
  # classic control (gymnax)
  cartpole:
    min: 21.64
    min_source: "random policy, 1000 episodes (experiments/random_scores.py)"
    max: 500
    max_source: "largest return: +1 per step, 500-step time limit (Gymnasium CartPole-v1 docs)"
  mountain_car_continuous:
    min: -33.13
    min_source: "random policy, 1000 episodes (experiments/random_scores.py)"
    max: 100
    max_source: "upper bound: +100 at the goal minus 0.1 a^2 per step (Gymnasium MountainCarContinuous-v0 docs)"
  frozen_lake:
    min: 0.011
    min_source: "random policy, 1000 episodes (experiments/random_scores.py)"
    max: 1
    max_source: "largest return: reward 1 only on reaching the goal (Gymnasium FrozenLake-v1 docs)"
  memory_chain:
    min: -0.04
    min_source: "random policy, 1000 episodes (experiments/random_scores.py); 0 in expectation, as for any feed-forward policy"
    max: 1
    max_source: "largest return: +1 for repeating the context bit at the last step (bsuite MemoryChain)"
  # MuJoCo on Brax (MJX). max: best_run, the best seed of any method in the runs being reported:
  # Brax's tasks are not Gymnasium's -v5 tasks (other rewards, termination and episode lengths),
  # so the paper's Gymnasium scores are no scale for them (normalised by those, our Brax returns
  # came out above 1, meaninglessly); a normalised score of 1 is "as good as our best run".
  ant:
    min: -17.55
    min_source: "random policy, 16 episodes (experiments/random_scores.py)"
    max: best_run
    max_source: "no published score of the Brax task"
  halfcheetah:
    min: -283.5
    min_source: "random policy, 16 episodes (experiments/random_scores.py)"
    max: best_run
    max_source: "no published score of the Brax task"
  hopper:
    min: 15.45
    min_source: "random policy, 32 episodes (experiments/random_scores.py)"
    max: best_run
    max_source: "no published score of the Brax task"
  humanoid:
    min: 114.8
    min_source: "random policy, 16 episodes (experiments/random_scores.py)"
    max: best_run
    max_source: "no published score of the Brax task"
  inverted_pendulum:
    min: 6.0
    min_source: "random policy, 32 episodes (experiments/random_scores.py)"
    max: 1000
    max_source: "largest return: +1 per step alive, 1000-step episodes (Brax inverted_pendulum, as Gymnasium InvertedPendulum-v5)"
  walker2d:
    min: 0.58
    min_source: "random policy, 16 episodes (experiments/random_scores.py)"
    max: best_run
    max_source: "no published score of the Brax task"
  # DM Control on MuJoCo Playground: every per-step reward lies in [0, 1] and episodes last
  # 1000 steps, so 1000 is the largest return (Tassa et al. 2018, DeepMind Control Suite).
  cartpole_swingup:
    min: 23.22
    min_source: "random policy, 16 episodes (experiments/random_scores.py)"
    max: 1000
    max_source: "largest return: rewards in [0, 1] over 1000 steps (DeepMind Control Suite)"
  cheetah_run:
    min: 3.574
    min_source: "random policy, 16 episodes (experiments/random_scores.py)"
    max: 1000
    max_source: "largest return: rewards in [0, 1] over 1000 steps (DeepMind Control Suite)"
  hopper_hop:
    min: 0.0327
    min_source: "random policy, 16 episodes (experiments/random_scores.py)"
    max: 1000
    max_source: "largest return: rewards in [0, 1] over 1000 steps (DeepMind Control Suite)"
  walker_walk:
    min: 33.09
    min_source: "random policy, 16 episodes (experiments/random_scores.py)"
    max: 1000
    max_source: "largest return: rewards in [0, 1] over 1000 steps (DeepMind Control Suite)"
  humanoid_walk:
    min: 3.047
    min_source: "random policy, 16 episodes (experiments/random_scores.py)"
    max: 1000
    max_source: "largest return: rewards in [0, 1] over 1000 steps (DeepMind Control Suite)"
  # Box2D on Gymnasium (the host-env bridge)
  lunar_lander:
    min: -189.7
    min_source: "random policy, 100 episodes (experiments/random_scores.py)"
    max: 200
    max_source: "the solved threshold: an episode scoring 200 or more is a solution (Gymnasium LunarLander-v3 docs)"
  bipedal_walker:
    min: -100.0
    min_source: "random policy, 100 episodes (experiments/random_scores.py)"
    max: 300
    max_source: "the solved threshold: 300 points in 1600 steps (Gymnasium BipedalWalker-v3 docs)"
  lunar_lander_continuous:
    min: -219.8
    min_source: "random policy, 100 episodes (experiments/random_scores.py)"
    max: 200
    max_source: "the solved threshold: an episode scoring 200 or more is a solution (Gymnasium LunarLander-v3 docs)"
  # MuJoCo -v5 on Gymnasium (the host-env bridge): the paper's tasks themselves. max: the best
  # per-env IQM of the paper's MuJoCo IQM table, as for the Brax ports above.
  ant_v5:
    min: -38.43
    min_source: "random policy, 16 episodes (experiments/random_scores.py)"
    max: 1470.8
    max_source: "paper, MuJoCo IQM table: PPO on Ant-v5"
  halfcheetah_v5:
    min: -272.5
    min_source: "random policy, 16 episodes (experiments/random_scores.py)"
    max: 3856.3
    max_source: "paper, MuJoCo IQM table: BPPO on HalfCheetah-v5"
  hopper_v5:
    min: 16.42
    min_source: "random policy, 16 episodes (experiments/random_scores.py)"
    max: 1321.6
    max_source: "paper, MuJoCo IQM table: BPPO on Hopper-v5"
  humanoid_v5:
    min: 106.3
    min_source: "random policy, 16 episodes (experiments/random_scores.py)"
    max: 1099.2
    max_source: "paper, MuJoCo IQM table: BPPO on Humanoid-v5"
  inverted_pendulum_v5:
    min: 5.0
    min_source: "random policy, 16 episodes (experiments/random_scores.py)"
    max: 1000
    max_source: "largest return: +1 per step alive, 1000-step episodes (Gymnasium InvertedPendulum-v5)"
  walker2d_v5:
    min: -0.5092
    min_source: "random policy, 16 episodes (experiments/random_scores.py)"
    max: 2697.3
    max_source: "paper, MuJoCo IQM table: BPPO on Walker2d-v5"
  # Procgen, easy mode, 200 training levels (the host bridge; procgen-mirror 0.10.7)
  coinrun:
    min: 2.7
    min_source: "random policy, 100 episodes on the training levels (experiments/random_scores.py)"
    max: 10
    max_source: "largest return: 10 for reaching the coin, the game's only reward (Procgen; Cobbe et al. 2020's R_max)"
  heist:
    min: 3.2
    min_source: "random policy, 100 episodes on the training levels (experiments/random_scores.py)"
    max: 10
    max_source: "largest return: 10 for reaching the gem, the game's only reward (Procgen; Cobbe et al. 2020's R_max)"
  jumper:
    min: 3.9
    min_source: "random policy, 100 episodes on the training levels (experiments/random_scores.py)"
    max: 10
    max_source: "largest return: 10 for reaching the carrot, the game's only reward (Procgen; Cobbe et al. 2020's R_max)"
  ninja:
    min: 2.6
    min_source: "random policy, 100 episodes on the training levels (experiments/random_scores.py)"
    max: 10
    max_source: "largest return: 10 for reaching the mushroom, the game's only reward (Procgen; Cobbe et al. 2020's R_max)"
