"""Motion planning (placeholder until simulation lands): the task plan's intentions."""

from __future__ import annotations


class MotionPlanner:
    def __init__(self, processor, task, threshold) -> None:
        self.processor = processor
        self.task = task

    def plan(self, trees, state):
        out = []
        for t in trees:
            for i in t.executing():
                if i not in out:
                    out.append(i)
        return out
