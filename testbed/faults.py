"""Fault injection from config: a robot dies (stops, drops its load, falls silent)."""
from __future__ import annotations


def kill_due(f, step: int, agents, robots, carry) -> None:
    """Kill robot f.kill_robot at step f.kill_step, or with f.kill_holding at the first step from
    then on at which it holds a claim or a load. f: the config's faults section."""
    if f.kill_step < 0 or not 0 <= f.kill_robot < len(agents):
        return
    a = agents[f.kill_robot]
    due = step == f.kill_step or (f.kill_holding and step > f.kill_step)
    if a.alive and due and (not f.kill_holding or a.target is not None):
        held = a.state   # "fetch" (a claim) or "carry" (a load) when kill_holding
        a.alive, a.state = False, "dead"
        a.events.append(f"killed:{held}:{a.target if a.target is not None else -1}")
        robots[f.kill_robot].stop()
        carry.drop(f.kill_robot)
