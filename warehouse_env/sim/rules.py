"""The rules at the simulator's door: an episode's inputs, and what each assignment may ask.

The rules an allocator's :class:`~warehouse_env.sim.allocation.Assignment` must keep, and what a
pre-positioning entry means, are stated in :mod:`~warehouse_env.sim.allocation`; this module
applies them: :func:`check_assignment` refuses an assignment naming its first offending entry
before the simulator changes anything, :func:`prepositioning_targets` reads which node each
pre-positioning entry targets and which sector it serves there, and :func:`check_episode` refuses
robot starts and tasks a warehouse cannot serve. They are pure functions of the state they are
given, apart from the simulator core so that it holds only state transitions, and so that the
error messages (which users read) sit together.
"""

from __future__ import annotations

import numpy as np

from warehouse_env.sim.allocation import AssignKind, Assignment, AssignmentError
from warehouse_env.types import RobotState, TaskSet
from warehouse_env.world.warehouse import Warehouse

LOADED = int(RobotState.LOADED)
KIND_TASK, KIND_SECTOR, KIND_NODE = (
    int(AssignKind.TASK),
    int(AssignKind.SECTOR),
    int(AssignKind.NODE),
)


def check_episode(warehouse: Warehouse, tasks: TaskSet, start: np.ndarray) -> None:
    """Refuses robot starts and tasks that ``warehouse`` cannot serve.

    Args:
        warehouse: The warehouse.
        tasks: The episode's real tasks.
        start: Start node of each robot. # (R,)

    Raises:
        ValueError: Naming the first robot or task at fault.
    """
    roadmap = warehouse.roadmap
    if start.ndim != 1 or start.size == 0:
        raise ValueError(f"robot_start must be a non-empty 1-D array; got shape {start.shape}")
    if not np.issubdtype(start.dtype, np.integer):
        raise ValueError(f"robot_start must hold node indices; got dtype {start.dtype}")
    bad = np.flatnonzero((start < 0) | (start >= roadmap.num_nodes))
    if bad.size:
        raise ValueError(f"robot_start[{bad[0]}] = {start[bad[0]]} is not a node index")
    off_core = np.flatnonzero(~roadmap.core_mask[start])
    if off_core.size:
        where = roadmap.describe_node(int(start[off_core[0]]))
        raise ValueError(
            f"robot {off_core[0]} starts at node {where}, which cannot reach the storage and "
            "stations"
        )
    if len(tasks):
        if tasks.pickup.max() >= roadmap.num_nodes or tasks.pickup.min() < 0:
            raise ValueError("a task's pickup is not a node of this warehouse")
        if (warehouse.distances.row_of[tasks.pickup] < 0).any():
            i = int(np.flatnonzero(warehouse.distances.row_of[tasks.pickup] < 0)[0])
            raise ValueError(f"task {i}'s pickup node {tasks.pickup[i]} is not a storage node")
        if (warehouse.distances.row_of[tasks.dropoff] < 0).any():
            i = int(np.flatnonzero(warehouse.distances.row_of[tasks.dropoff] < 0)[0])
            raise ValueError(f"task {i}'s drop-off node {tasks.dropoff[i]} is not a station")


def check_assignment(
    a: Assignment,
    *,
    warehouse: Warehouse,
    task_set: TaskSet,
    now_s: float,
    published: int,
    task_picked: np.ndarray,
    task_picked_by: np.ndarray,
    robot_state: np.ndarray,
    robot_task: np.ndarray,
) -> None:
    """Checks ``a`` against the rules of :mod:`~warehouse_env.sim.allocation` at ``now_s``.

    Args:
        a: The assignment.
        warehouse: The warehouse.
        task_set: The episode's real tasks.
        now_s: Simulation time.
        published: Tasks ``[0, published)`` are published.
        task_picked: Whether each task is picked up. # (N,) bool
        task_picked_by: Robot that picked each task up, -1 if none. # (N,) int64
        robot_state: :class:`~warehouse_env.types.RobotState` of each robot. # (R,) int8
        robot_task: Task each robot is fetching or carrying, -1 if none. # (R,) int64

    Raises:
        AssignmentError: Naming the first entry that breaks a rule.
    """
    keeps = keeps_rules(
        a,
        warehouse=warehouse,
        num_tasks=len(task_set),
        published=published,
        task_picked=task_picked,
        robot_state=robot_state,
    )
    if not keeps:  # find the first offending entry, and say what it breaks
        explain_violation(
            a,
            warehouse=warehouse,
            task_set=task_set,
            now_s=now_s,
            published=published,
            task_picked=task_picked,
            task_picked_by=task_picked_by,
            robot_state=robot_state,
            robot_task=robot_task,
        )


def keeps_rules(
    a: Assignment,
    *,
    warehouse: Warehouse,
    num_tasks: int,
    published: int,
    task_picked: np.ndarray,
    robot_state: np.ndarray,
) -> bool:
    """Whether ``a`` keeps every rule :func:`explain_violation` checks, in a few whole-array
    tests (the decision step's hot path: an assignment is almost always valid)."""
    robot, kind, target = a.robot, a.kind, a.target
    if robot.size == 0:
        return True
    if robot.min() < 0 or robot.max() >= robot_state.size or np.bincount(robot).max() > 1:
        return False
    if kind.min() < KIND_TASK or kind.max() > KIND_NODE or (robot_state[robot] == LOADED).any():
        return False
    is_task = kind == KIND_TASK
    if is_task.any():
        tasks = target[is_task]
        # published <= num_tasks: ids below it exist and are published
        if tasks.min() < 0 or tasks.max() >= min(published, num_tasks):
            return False
        if tasks.size > 1:
            ordered = np.sort(tasks)
            if (ordered[1:] == ordered[:-1]).any():
                return False
        if task_picked[tasks].any():
            return False
    is_sector, is_node = kind == KIND_SECTOR, kind == KIND_NODE
    lam = warehouse.sectors.num_sectors
    if is_sector.any():
        sectors = target[is_sector]
        if sectors.min() < 0 or sectors.max() >= lam:
            return False
    if is_node.any():
        nodes, tags = target[is_node], a.sector[is_node]
        if nodes.min() < 0 or nodes.max() >= warehouse.roadmap.num_nodes:
            return False
        if not warehouse.roadmap.core_mask[nodes].all() or tags.min() < -1 or tags.max() >= lam:
            return False
    pre = is_sector | is_node
    return not (pre.any() and np.isnan(a.hold_until_s[pre]).any())


def explain_violation(
    a: Assignment,
    *,
    warehouse: Warehouse,
    task_set: TaskSet,
    now_s: float,
    published: int,
    task_picked: np.ndarray,
    task_picked_by: np.ndarray,
    robot_state: np.ndarray,
    robot_task: np.ndarray,
) -> None:
    """Raises :class:`AssignmentError` naming the first entry of ``a`` that breaks a rule (the
    arguments of :func:`check_assignment`); returns when none does."""
    r_count = int(robot_state.size)
    bad = np.flatnonzero((a.robot < 0) | (a.robot >= r_count))
    if bad.size:
        raise AssignmentError(
            f"entry {bad[0]}: robot {a.robot[bad[0]]} does not exist (0..{r_count - 1})"
        )
    seen = np.zeros(r_count, dtype=np.int64)
    np.add.at(seen, a.robot, 1)
    if (seen > 1).any():
        robot = int(np.flatnonzero(seen > 1)[0])
        raise AssignmentError(f"robot {robot} appears more than once in one assignment")
    bad = np.flatnonzero((a.kind < KIND_TASK) | (a.kind > KIND_NODE))
    if bad.size:
        raise AssignmentError(f"entry {bad[0]}: unknown kind {a.kind[bad[0]]}")
    loaded = np.flatnonzero(robot_state[a.robot] == LOADED)
    if loaded.size:
        raise AssignmentError(
            f"entry {loaded[0]}: robot {a.robot[loaded[0]]} is loaded (carrying task "
            f"{robot_task[a.robot[loaded[0]]]}) and cannot be re-assigned"
        )
    task_entries = np.flatnonzero(a.kind == KIND_TASK)
    tasks = a.target[task_entries]

    def entry(j: int) -> str:  # "entry 3: robot 5 -> task 17"
        i = int(task_entries[j])
        return f"entry {i}: robot {a.robot[i]} -> task {a.target[i]}"

    bad = np.flatnonzero((tasks < 0) | (tasks >= len(task_set)))
    if bad.size:
        raise AssignmentError(
            f"{entry(bad[0])}: task {tasks[bad[0]]} does not exist (0..{len(task_set) - 1})"
        )
    if np.unique(tasks).size != tasks.size:
        values, counts = np.unique(tasks, return_counts=True)
        task = values[np.argmax(counts > 1)]
        robots = a.robot[task_entries[tasks == task]].tolist()
        raise AssignmentError(f"task {task} is given to more than one robot ({robots})")
    unpublished = np.flatnonzero(tasks >= published)
    if unpublished.size:
        j = unpublished[0]
        raise AssignmentError(
            f"{entry(j)}: task {tasks[j]} is not published yet (publish time "
            f"{task_set.publish_s[tasks[j]]:.1f} s, now {now_s:.1f} s)"
        )
    picked = np.flatnonzero(task_picked[tasks])
    if picked.size:
        j = picked[0]
        raise AssignmentError(
            f"{entry(j)}: task {tasks[j]} is already picked up (by robot "
            f"{task_picked_by[tasks[j]]})"
        )
    sector_entries = np.flatnonzero(a.kind == KIND_SECTOR)
    sectors = a.target[sector_entries]
    lam = warehouse.sectors.num_sectors
    bad = np.flatnonzero((sectors < 0) | (sectors >= lam))
    if bad.size:
        i = sector_entries[bad[0]]
        raise AssignmentError(
            f"entry {i}: robot {a.robot[i]} -> sector {a.target[i]}: sector {a.target[i]} "
            f"does not exist (0..{lam - 1})"
        )
    node_entries = np.flatnonzero(a.kind == KIND_NODE)
    nodes = a.target[node_entries]
    roadmap = warehouse.roadmap
    bad = np.flatnonzero((nodes < 0) | (nodes >= roadmap.num_nodes))
    if bad.size:
        i = node_entries[bad[0]]
        raise AssignmentError(
            f"entry {i}: robot {a.robot[i]} -> node {a.target[i]}: the node does not exist "
            f"(0..{roadmap.num_nodes - 1})"
        )
    bad = np.flatnonzero(~roadmap.core_mask[nodes])
    if bad.size:
        i = node_entries[bad[0]]
        raise AssignmentError(
            f"entry {i}: robot {a.robot[i]} -> node {roadmap.describe_node(int(a.target[i]))}: "
            "the node is unreachable (not connected both ways to the storage and stations)"
        )
    tags = a.sector[node_entries]
    bad = np.flatnonzero((tags < -1) | (tags >= lam))
    if bad.size:
        i = node_entries[bad[0]]
        raise AssignmentError(
            f"entry {i}: robot {a.robot[i]} -> node {a.target[i]}: sector {a.sector[i]} "
            f"does not exist (-1 or 0..{lam - 1})"
        )
    pre = np.flatnonzero((a.kind == KIND_SECTOR) | (a.kind == KIND_NODE))
    if np.isnan(a.hold_until_s[pre]).any():
        i = pre[np.flatnonzero(np.isnan(a.hold_until_s[pre]))[0]]
        raise AssignmentError(f"entry {i}: robot {a.robot[i]} has hold_until_s = NaN")


def prepositioning_targets(
    a: Assignment, warehouse: Warehouse
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pre-positioning entries of a (checked) assignment, their target nodes and the sectors
    they serve there.

    Returns:
        ``is_pre``: whether each entry pre-positions (SECTOR or NODE). # (k,) bool
        ``node``: its target node (a SECTOR's centre; a NODE's target), -1 for the others.
            # (k,) int64
        ``sector``: the sector it serves (a SECTOR's target; a NODE's ``sector``, or when that
            is -1 the node's own sector, -1 off the storage), -1 for the others. # (k,) int64
    """
    kind, target = a.kind, a.target
    is_pre = (kind == KIND_SECTOR) | (kind == KIND_NODE)
    node_of = np.where(
        kind == KIND_SECTOR,
        warehouse.sectors.centre[np.where(kind == KIND_SECTOR, target, 0)],
        np.where(kind == KIND_NODE, target, -1),
    )
    own = warehouse.roadmap.sector[np.maximum(node_of, 0)]
    tag = np.where(kind == KIND_SECTOR, target, np.where(a.sector >= 0, a.sector, own))
    tag = np.where(is_pre, tag, -1)
    return is_pre, node_of, tag
