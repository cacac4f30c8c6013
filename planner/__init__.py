"""PAD planner package."""
