"""Lockstep evaluation gives the same episodes as one-at-a-time evaluation, and isolates failures."""

from deder_training.evaluation import evaluate
from deder_training.lockstep import act_each, run_lockstep
from deder_training.policies import expert_factory
from deder_training.sim.procgen import generate_tasks


class _Batched:
    """The expert factory, marked batch-capable (act_batch = one act per policy)."""

    act_batch = staticmethod(act_each)

    def __call__(self, task, seed):
        return expert_factory(task, seed)


class _Broken:
    def reset(self, task_description):
        pass

    def act(self, observation):
        raise RuntimeError("boom")


def test_lockstep_matches_sequential_evaluation():
    tasks = generate_tasks(6, seed=3)
    seq = evaluate(expert_factory, tasks, seeds=[0], max_steps=50)
    lock = evaluate(_Batched(), tasks, seeds=[0], max_steps=50, batch_size=4)
    assert [(e.task_id, e.won, e.gc, e.steps) for e in seq.episodes] == \
           [(e.task_id, e.won, e.gc, e.steps) for e in lock.episodes]
    assert lock.sr_mean == 100.0


def test_a_raising_policy_fails_alone():
    tasks = generate_tasks(2, seed=5)
    played = run_lockstep([(_Broken(), tasks[0]), (expert_factory(tasks[1], 0), tasks[1])], max_steps=5)
    (env_bad, errors_bad), (env_ok, errors_ok) = played
    assert errors_bad == 5 and not env_bad.won
    assert errors_ok == 0 and env_ok.steps >= 1
