"""What crosses the wire between the ground service and the companions.

Message schemas are pydantic v2 models with units and ranges in their fields; the plan
(:mod:`protocol.plan`) is the same type the planner writes to disk and the companions fly.
"""
