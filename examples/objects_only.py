"""A custom communication policy: the semantic mode without the scene description. Robots send
object events, claims and status (their headers and heartbeats too) but no sparse anchors and
no bird's-eye edges, so nothing of the walls crosses the channel and no robot fixes its
position against a teammate's anchors.

    testbed run warehouse --mode examples.objects_only:ObjectsOnly

Run from the repository root (the current directory is searched for `module:Class`), or
install your own package and name the class the same way."""
from testbed.modes.semantic import Semantic


class ObjectsOnly(Semantic):
    edges = False   # no edge front end: PiDiNet is not even loaded

    def start(self) -> None:
        super().start()        # the radio, one SemanticTalker and one Fusion per robot
        self.frames_seen = 0

    def after_frames(self, frames, t: float) -> None:
        """A frame's detections are already in the robot's object table (the episode mapped
        them); the talker sends what changed there every step. Anchors and edges: none."""
        self.frames_seen += len(frames)
