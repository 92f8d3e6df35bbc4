"""Pixel observations: the CNN torsos, frames kept uint8 from the env to the rollout buffer,
scaled inside the network, never normalised, and the memory planner's count."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from overlap_jax.run import memory
from overlap_jax.core import networks
from overlap_jax.run.config import ConfigError
from overlap_jax.core.trainer import Trainer

import learning
from conftest import load

MINATAR = ["env=gymnax:Breakout-MinAtar", "algo=ppo", "num_envs=2", "num_steps=8", "epochs=1",
           "minibatches=1", "total_steps=16", "eval_every=0"]


def _convs(tree: dict) -> list[tuple[str, tuple[int, ...]]]:
    """(module name, kernel shape) of every Conv in a params tree, in call order."""
    return [(k, tuple(v["kernel"].shape)) for k, v in tree.items() if k.startswith("Conv_")]


def test_impala_has_three_stacks_of_a_conv_a_pool_and_two_residual_blocks():
    """Espeholt et al. 2018: stacks of 16, 32, 32 channels, each a 3x3 conv, a 3x3/2 max-pool
    and two residual blocks of two 3x3 convs; then ReLU and a 256-unit dense layer."""
    cnn = networks.ImpalaCNN()
    x = jnp.zeros((2, 64, 64, 3))
    params = jax.eval_shape(cnn.init, jax.random.PRNGKey(0), x)["params"]  # shapes, no compute
    convs = sorted(_convs(params), key=lambda kv: int(kv[0].split("_")[1]))
    assert len(convs) == 15  # 3 stacks x (1 + 2 blocks x 2)
    widths = [shape[-1] for _, shape in convs]
    assert widths == [16] * 5 + [32] * 5 + [32] * 5
    assert all(shape[:2] == (3, 3) for _, shape in convs)
    assert [shape[2] for _, shape in convs][:6] == [3, 16, 16, 16, 16, 16]  # stack 2 reads 16
    assert params["Dense_0"]["kernel"].shape == (8 * 8 * 32, 256)  # 64 -> 32 -> 16 -> 8
    out = jax.eval_shape(cnn.apply, {"params": params}, x)
    assert out.shape == (2, 256)
    # residual blocks: with every block's second conv zeroed, each block is the identity, so the
    # output depends on the stacks' first convs alone
    blocks = {f"Conv_{i}" for s in (0, 5, 10) for i in (s + 2, s + 4)}
    firsts = {f"Conv_{i}" for s in (0, 5, 10) for i in (s + 1, s + 3)}
    # 16x16 frames: the same layers (the dense layer reads 2x2x32), a fraction of the compute
    params = cnn.init(jax.random.PRNGKey(0), jnp.zeros((1, 16, 16, 3)))["params"]
    zeroed = {k: (jax.tree.map(jnp.zeros_like, v) if k in blocks else v) for k, v in params.items()}
    other = {k: (jax.tree.map(lambda a: a + 1.0, v) if k in firsts else v) for k, v in zeroed.items()}
    x = jax.random.uniform(jax.random.PRNGKey(2), (2, 16, 16, 3))
    assert bool(jnp.all(cnn.apply({"params": params}, x) >= 0))  # ReLU after the dense
    np.testing.assert_allclose(np.asarray(cnn.apply({"params": zeroed}, x)),
                               np.asarray(cnn.apply({"params": other}, x)), rtol=1e-6, atol=1e-6)


def test_small_and_nature_cnns_and_the_torso_for_each_shape():
    small = networks.SmallCNN()
    p = jax.eval_shape(small.init, jax.random.PRNGKey(0), jnp.zeros((1, 10, 10, 4)))["params"]
    assert _convs(p) == [("Conv_0", (3, 3, 4, 16))] and p["Dense_0"]["kernel"].shape == (8 * 8 * 16, 128)
    nature = networks.NatureCNN()
    p = jax.eval_shape(nature.init, jax.random.PRNGKey(0), jnp.zeros((1, 64, 64, 3)))["params"]
    assert [s for _, s in _convs(p)] == [(8, 8, 3, 32), (4, 4, 32, 64), (3, 3, 64, 64)]
    assert p["Dense_0"]["kernel"].shape == (4 * 4 * 64, 512)  # 64 -> 15 -> 6 -> 4
    assert networks.torso_for(None, (4,)) == "mlp"
    assert networks.torso_for(None, (10, 10, 4)) == "small"
    assert networks.torso_for(None, (64, 64, 3)) == "impala"
    assert networks.torso_for("nature", (64, 64, 3)) == "nature"


@pytest.mark.parametrize("padding, strides, kernel", [("SAME", (1, 1), (3, 3)), ("VALID", (4, 4), (8, 8)),
                                                       ("VALID", (2, 2), (3, 3))])
def test_conv_as_patches_equals_the_convolution(padding, strides, kernel):
    """On CPU ``Conv`` multiplies image patches by the kernel matrix; the sums are a convolution's."""
    x = jax.random.uniform(jax.random.PRNGKey(1), (3, 21, 17, 5))
    conv = networks.Conv(7, kernel, strides, padding)
    p = conv.init(jax.random.PRNGKey(0), x)
    ref = jax.lax.conv_general_dilated(x, p["params"]["kernel"], strides, padding,
                                       dimension_numbers=("NHWC", "HWIO", "NHWC")) + p["params"]["bias"]
    for impl in ("patches", "lax"):  # auto is patches on CPU; each forced one is the same conv
        got = networks.Conv(7, kernel, strides, padding, impl=impl).apply(p, x)
        assert got.shape == ref.shape
        np.testing.assert_allclose(np.asarray(got), np.asarray(ref), rtol=1e-5, atol=1e-5)


def test_torso_scales_frames_inside_and_keeps_leading_axes():
    """uint8 frames [T, N, H, W, C] -> float features [T, N, F]; obs_scale applied in the torso."""
    torso = networks.Torso("small", 3, 1.0 / 255.0)
    frames = jax.random.randint(jax.random.PRNGKey(0), (5, 3, 10, 10, 4), 0, 256).astype(jnp.uint8)
    p = torso.init(jax.random.PRNGKey(1), frames[0])
    out = torso.apply(p, frames)
    assert out.shape == (5, 3, 128) and out.dtype == jnp.float32
    flat = torso.apply(p, frames.reshape((15, 10, 10, 4)))
    np.testing.assert_allclose(np.asarray(out.reshape(15, 128)), np.asarray(flat), rtol=1e-6, atol=1e-6)
    unscaled = networks.Torso("small", 3, 1.0).apply(p, frames.astype(jnp.float32) / 255.0)
    np.testing.assert_allclose(np.asarray(out), np.asarray(unscaled), rtol=1e-5, atol=1e-6)


def test_minatar_frames_stay_uint8_in_the_rollout_buffer():
    """Breakout-MinAtar's 10x10x4 binary frames: uint8 in the env state, the trajectory and the
    SGD batch; the small CNN; no normalisation; the planner counts 1 byte per pixel."""
    cfg = load(*MINATAR)
    tr = Trainer(cfg.static)
    assert tr.spec.shape == (10, 10, 4) and tr.spec.obs_dtype == "uint8"
    assert cfg.static.normalize_obs and tr.torso == "small" and tr.normalize_obs is False
    state = tr.init(jax.random.PRNGKey(0), cfg.hyper)
    assert state.env_state.obs.dtype == jnp.uint8 and state.env_state.obs.shape == (2, 10, 10, 4)
    _, traj, batch, _, _ = jax.jit(lambda st: tr.collect(st.params, st.obs_stats, st.env_state, st.key,
                                                      cfg.hyper))(state)
    assert traj.obs.dtype == jnp.uint8 and traj.obs.shape == (8, 2, 10, 10, 4)
    assert traj.final_obs.dtype == jnp.uint8 and batch.obs.dtype == jnp.uint8
    assert set(np.unique(np.asarray(traj.obs))) <= {0, 1}
    tr_shapes = jax.eval_shape(lambda st: memory.transition_shapes(tr, st), state)
    assert tr_shapes.obs.dtype == jnp.uint8
    assert memory.tree_bytes(tr_shapes.obs) == 2 * 10 * 10 * 4  # num_envs x frame, 1 byte each
    assert memory.cnn_bytes(tr) > 0


def test_pixel_options_are_checked_before_anything_compiles():
    with pytest.raises(ConfigError, match=r"^network.torso=impala is a CNN for image observations; "
                                          r"cartpole has vector observations"):
        load("env=cartpole", "network.torso=impala")
    with pytest.raises(ConfigError, match=r"^network.torso=nature needs frames of at least 36x36"):
        load(*MINATAR, "network.torso=nature")
    with pytest.raises(ConfigError, match="network.torso must be one of mlp, impala, nature, small"):
        load(*MINATAR, "network.torso=resnet")
    # normalize_obs (true by default) is about vector observations: frames are never normalised
    assert load(*MINATAR).static.normalize_obs is True


def test_frame_pool_is_the_mean_of_each_block_before_the_cnn():
    """``network.frame_pool=k``: the CNN sees each k x k block's mean (64x64 -> 64/k a side), so
    the null torso and the planner follow the pooled size; a frame side it does not divide, or
    vector observations, are refused in one line."""
    frames = jax.random.randint(jax.random.PRNGKey(0), (3, 2, 12, 16, 3), 0, 256).astype(jnp.uint8)
    torso = networks.Torso("small", 3, 1.0 / 255.0, frame_pool=4)
    p = torso.init(jax.random.PRNGKey(1), frames[0])
    assert p["params"]["SmallCNN_0"]["Dense_0"]["kernel"].shape == (1 * 2 * 16, 128)  # 12x16 -> 3x4 -> 1x2
    mean = frames.astype(jnp.float32).reshape(3, 2, 3, 4, 4, 4, 3).mean(axis=(3, 5)) / 255.0
    want = networks.Torso("small", 3, 1.0).apply(p, mean)
    np.testing.assert_allclose(np.asarray(torso.apply(p, frames)), np.asarray(want), rtol=1e-5, atol=1e-6)
    assert networks.pooled_shape((64, 64, 3), 4) == (16, 16, 3) and networks.pooled_shape((4,), 1) == (4,)
    # an mlp torso on frames flattens the pooled frame, as the planner counts it
    flat = networks.Torso("mlp", 3, 1.0 / 255.0, frame_pool=4).apply({}, frames)
    np.testing.assert_allclose(np.asarray(flat), np.asarray(mean.reshape(3, 2, -1)), rtol=1e-6)
    # 64x64 frames at k = 2: impala (32 a side); at k = 4: small (16 a side), and fewer activations
    assert networks.torso_for(None, networks.pooled_shape((64, 64, 3), 2)) == "impala"
    assert networks.torso_for(None, networks.pooled_shape((64, 64, 3), 4)) == "small"
    tr = Trainer(load(*MINATAR, "network.frame_pool=2").static)
    assert tr.frame_shape == (5, 5, 4) and memory.cnn_bytes(tr) < memory.cnn_bytes(Trainer(load(*MINATAR).static))
    with pytest.raises(ConfigError, match=r"^network.frame_pool must divide the frame's sides "
                                          r"\(gymnax:Breakout-MinAtar's are 10x10\), got 3$"):
        load(*MINATAR, "network.frame_pool=3")
    with pytest.raises(ConfigError, match=r"^network.frame_pool pools image frames; cartpole has vector"):
        load("env=cartpole", "network.frame_pool=2")
    with pytest.raises(ConfigError, match=r"^network.torso=small needs frames of at least 3x3 .* 2x2 after "
                                          r"network.frame_pool=5$"):
        load(*MINATAR, "network.frame_pool=5")


@pytest.mark.slow
def test_ppo_learns_breakout_minatar_beyond_a_random_policy():
    """ppo with the small CNN on Breakout-MinAtar's uint8 frames, 8 envs x 64 steps, lr 1e-3,
    8,192 env steps = 16 updates (``learning.BREAKOUT_MINATAR``): at least 1 of 3 seeds scores
    >= 0.6, where a random policy scores 0.34 (std 0.48 over 64 episodes,
    experiments/random_scores.py; a seed's score averages the episodes of 10 updates).

    Measured (2-core AMD EPYC under load, results/learning_tests/rates.csv, 2026-12-21): 32 of 32
    seeds in [0.7, 2.2], median 1.5; 0 below 0.6 (95% upper bound of p 0.089): the test fails
    with probability 0 at the measured rate, 7.1e-4 per run at that bound. (Longer layouts, in
    the CSV too: 16 envs x 16,384 steps, 32 of 32 in [1.4, 2.4]; x 24,576 steps, in [2.6, 3.8];
    too slow for the suite.) With the advantages' sign flipped all 4 seeds score 0.0: the test
    fails."""
    learning.BREAKOUT_MINATAR.assert_passes()
