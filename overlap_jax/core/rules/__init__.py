"""Update rules: how one prepared on-policy batch becomes new parameters.

One module per rule, each self-contained: its options (declared with ``options.opt``), its
cross-checks, its capabilities, its step and its metrics, and one line that registers it.

* ``base``: the contract (``Rule``), the model handle a rule is built from (``Model``) and its
  inputs and outputs (``Batch``, ``Segments``, ``RuleMetrics``);
* ``losses``: the surrogate's policy terms, the value loss, shuffled minibatch epochs;
* ``registry``: ``RULES``, ``register``, ``rule_of`` / ``make_rule``;
* ``sgd``: ``MinibatchSGD``, the paper's Algorithm 1 update (every surrogate of the table);
* ``natural``: ``NaturalStep`` (trpo, btrpo_natural), a trust-region natural step.

Importing this package imports (and so registers) every rule module below.
"""

from overlap_jax.core.rules import natural, sgd  # noqa: F401  (each module registers its rule)
