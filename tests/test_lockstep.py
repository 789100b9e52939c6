"""Lockstep evaluation gives the same episodes as one-at-a-time evaluation, and isolates failures."""

import pytest

from deder_training.evaluation.harness import evaluate
from deder_training.evaluation.policies import expert_factory
from deder_training.sim.lockstep import act_each, run_lockstep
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


class _Recorder:
    """Acts by the admissible plans it is handed (the first GotoLocation), remembering what it saw."""

    wants_admissible = True

    def __init__(self):
        self.seen, self.admissible = [], []

    def reset(self, task_description):
        pass

    def act(self, observation, admissible=()):
        self.seen.append(observation)
        self.admissible.append(list(admissible))
        return next(p for p in admissible if p.startswith("GotoLocation"))


def test_the_runner_hands_admissible_plans_and_reports_each_step_with_its_observation():
    """One runner for every rollout: a policy with wants_admissible gets this state's admissible plans
    (also beside a batched policy), on_step reports the observation each plan was made from, and
    raise_errors lets a policy's exception through (the expert writing D_exp must not fail quietly)."""
    tasks = generate_tasks(2, seed=7)
    recorder, steps = _Recorder(), []
    run_lockstep([(recorder, tasks[0]), (expert_factory(tasks[1], 0), tasks[1])], max_steps=3,
                 on_step=lambda i, observation, plan, result: steps.append((i, observation, plan, result.accepted)))
    mine = [(o, p) for i, o, p, _ in steps if i == 0]
    assert [o for o, _ in mine] == recorder.seen and len(mine) == 3
    assert all(a and p in a for (_, p), a in zip(mine, recorder.admissible, strict=True))
    assert all(accepted for i, _, _, accepted in steps if i == 0)
    with pytest.raises(RuntimeError, match="boom"):
        run_lockstep([(_Broken(), tasks[0])], max_steps=3, raise_errors=True)
