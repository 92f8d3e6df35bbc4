"""The pure core: what runs inside the compiled program (trainer, rollout, gae, surrogates,
divergences, constraints, optim, normalize, networks, cores, rowmap, options, ``rules/``).
It imports ``overlap_jax.envs`` and itself, never ``run`` or ``tools`` (docs/layout.md)."""
