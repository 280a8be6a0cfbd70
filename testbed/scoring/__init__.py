"""Scoring of an episode against ground truth: detections, the shared scene, the entity log and
the checks over it. The robots never see any of this."""
