"""The body model, the ground floor every other module stands on (docs/body.md).

- :mod:`~bodyschema.body.layout` — the parameter layout: named blocks of the flat parameter vector,
  their offsets, priors, fixed blocks, gauge and the identifiable rank.
- :mod:`~bodyschema.body.kinematics` — the serial chain (:class:`Chain`) and its compiled kernels.
- :mod:`~bodyschema.body.tree` — kinematic trees (:class:`Body`): joints with parents, coupled
  joints, markers and camera mounts on any link.

Nothing here does I/O or reads configuration.
"""
