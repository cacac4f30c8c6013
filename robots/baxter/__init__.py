"""The Rethink Baxter: MJCF model, scene, MuJoCo and Pinocchio loaders."""
