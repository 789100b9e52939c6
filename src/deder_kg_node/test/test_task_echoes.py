"""TaskEchoes: a task kg_node announced itself is skipped once when it comes back, within the window."""

from deder_kg_node.task_echoes import TaskEchoes


def test_an_announced_task_is_an_echo_once_in_order_and_within_the_window() -> None:
    echoes = TaskEchoes(window_s=5.0)
    echoes.announced("put a pen on desk.", now=0.0)
    echoes.announced("put a mug in sink.", now=1.0)
    assert echoes.is_echo("put a pen on desk.", now=2.0)
    assert not echoes.is_echo("put a pen on desk.", now=2.1)  # its one echo was used: a real task
    assert not echoes.is_echo("put a cup on shelf.", now=2.2)  # never announced: a real task
    assert not echoes.is_echo("put a mug in sink.", now=6.5)  # expired: 5.5 s after its announcement


def test_a_burst_of_announcements_read_through_a_keep_last_1_topic_is_all_echo() -> None:
    """A reader of the latched (depth 1) /deder/task misses announcements published back to back: the
    newest that does come back is an echo and takes the missed ones with it, so none starts an episode."""
    echoes = TaskEchoes(window_s=5.0)
    for i, task in enumerate(("put a pen on desk.", "put a mug in sink.", "put a cd in safe.")):
        echoes.announced(task, now=0.1 * i)
    assert echoes.is_echo("put a cd in safe.", now=0.5)  # the first two were overwritten before delivery
    assert not echoes.is_echo("put a pen on desk.", now=0.6)  # gone with it: now a real task
