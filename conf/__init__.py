"""Hydra config tree of bodyschema, shipped as the package ``bodyschema.conf``."""
