"""Where a real arm is: --robot NAME=ADDRESS, or the task's own `address:` under the arm."""

import pytest

from fondue_cli.errors import FondueError
from fondue_cli.run.robots import parse_robots
from fondue_cli.task.load import load_task_text

TASK = """fondue: 1
duration: 2.0
arms:
  left: {base: {position: [0, 0.4, 0]}, address: 172.16.0.2, goal: {position: [0.5, 0.5, 0.3]}}
  right: {base: {position: [0, -0.4, 0]}, goal: {position: [0.5, -0.3, 0.3]}}
"""


def test_the_task_gives_addresses_and_the_command_line_overrides():
    task = load_task_text(TASK, "two.yaml")
    defaults = {n: a.address for n, a in task.arms.items()}
    assert defaults == {"left": "172.16.0.2", "right": None}
    assert parse_robots(["right=172.16.0.3"], tuple(task.arms), defaults) == {
        "left": "172.16.0.2", "right": "172.16.0.3"}
    assert parse_robots(["left=127.0.0.1", "right=127.0.0.2"], tuple(task.arms), defaults)["left"] == "127.0.0.1"
    with pytest.raises(FondueError, match="no robot address for arm 'right'.*address:"):
        parse_robots([], tuple(task.arms), defaults)
