"""Command modules of the ``pad`` CLI; each has ``register(app)``."""
