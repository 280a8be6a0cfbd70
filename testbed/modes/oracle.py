"""A perfect channel: one knowledge for the whole team, and every robot's pose, load and goal
reach everyone instantly (the upper bound)."""
from testbed.scene.teammates import Teammate
from testbed.modes.base import Mode


class Oracle(Mode):
    def knowledge(self, n_robots: int):
        shared = self.own_knowledge(0, searched=False)   # one map: nobody looks where another did
        shared.shared = True
        return [shared] * n_robots

    def after_step(self, t: float, step: int) -> None:
        for a in self.ep.agents:
            if a.alive:
                a.know.teammates[a.id] = Teammate(tuple(a.pose[:2]), t, a.busy(), a.goal, heard=t)
        super().after_step(t, step)

    def comm_bits(self):
        return None   # shared memory: nothing is encoded
