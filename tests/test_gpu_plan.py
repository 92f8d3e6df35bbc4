"""experiments/gpu_plan.py: the device calls still to make, as data."""

from __future__ import annotations

import pytest

from conftest import experiment

plan = experiment("gpu_plan")


def test_every_call_names_a_program_of_its_suite_and_fits_a_call_where_measured():
    """Each job is a paper program (suite, env, algos known), no job is planned twice, every
    call carries a wheel directory, and a call whose throughput was measured fits the call's
    deadline less the packing time."""
    seen = set()
    for call in plan.CALLS:
        assert call.wheels in (".whl", ".whl_dmc") and call.jobs
        for spec in call.jobs:
            suite, job = plan.job_of(spec, "/nonexistent")
            assert job.status == "new" and job.rows == 9 * len(job.algos)
            assert spec not in seen
            seen.add(spec)
        done, est = plan.status(call, "/nonexistent")
        assert not done and (est is None or est <= plan.CALL_S - 20), (call.name, est)
    # the paper's four methods on halfcheetah and on each of DM Control's five tasks
    assert {s.split(":")[1] for s in seen} == {"halfcheetah", "cartpole_swingup", "walker_walk", "cheetah_run",
                                               "hopper_hop", "humanoid_walk"}


def test_a_job_that_is_not_a_program_of_the_suite_is_refused():
    with pytest.raises(plan.paper.ConfigError, match="has no env 'nowhere'"):
        plan.job_of("mujoco:nowhere:ppo", "/nonexistent")


def test_the_command_is_the_chain_of_the_calls_jobs_at_a_commit():
    call = plan.CALLS[0]
    text = plan.command(call, "abc123")
    assert text.startswith('export OVERLAP_JAX_COMMIT=abc123 WHEELS=.whl && JOBS="mujoco:halfcheetah:ppo" ')
    assert "DEADLINE=555 bash experiments/gpu_chain.sh" in text


def test_the_list_shows_every_call(capsys):
    assert plan.main([]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == len(plan.CALLS) and out[0].startswith("mujoco-halfcheetah-ppo")
