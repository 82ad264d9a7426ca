"""Hydra config tree of bodyschema, shipped as the package ``bodyschema.conf``.

Importing it (Hydra does, to read ``pkg://bodyschema.conf``) registers the launcher ``hydra/launcher=local``
that ``config.yaml`` chooses, also where Hydra's plugin scan cannot list it (an editable install).
"""

from hydra_plugins.bodyschema_launcher.resuming_joblib import register

register()
