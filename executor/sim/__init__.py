"""The executor's simulated workcell (MuJoCo): the world, its assembly physics, the geometry of
its objects, random initial scenes, AR-marker tracking with noise, and off-screen rendering.

The robot's skills and step loop (executor.run, executor.skills) act on it only through what a
real robot would have: joint commands, its own joint sensors, and the marker tracker.
"""
