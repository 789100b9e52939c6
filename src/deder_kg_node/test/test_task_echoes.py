"""TaskEchoes: a task kg_node announced itself is skipped once when it comes back, within the window."""

from deder_kg_node.task_echoes import TaskEchoes


def test_an_announced_task_is_an_echo_once_in_order_and_within_the_window() -> None:
    echoes = TaskEchoes(window_s=5.0)
    echoes.announced("put a pen on desk.", now=0.0)
    echoes.announced("put a mug in sink.", now=1.0)
    assert not echoes.is_echo("put a mug in sink.", now=1.5)  # not the oldest announcement: a real task
    assert echoes.is_echo("put a pen on desk.", now=2.0)
    assert not echoes.is_echo("put a pen on desk.", now=2.1)  # its one echo was used
    assert not echoes.is_echo("put a mug in sink.", now=6.5)  # expired: 5.5 s after its announcement
