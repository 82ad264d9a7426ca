# @package _global_
# Bodies that bend under their own weight (docs/compliance.md): the bending dual_arm and arm12, learned
# as rigid (compliance=none), with joint compliance and with joint + lateral compliance, by DIRECT-L and
# random selection, 20 seeds. Run: bodyschema-run -m experiment=compliance
# The reference with the truth's compliance known, into the same folder:
#   bodyschema-run -m experiment=compliance hydra.sweeper.params.compliance=joint hydra.sweeper.params.selector=random compliance.known=true
eval_every: 10

hydra:
  sweep:
    dir: multirun/compliance
  sweeper:
    params:
      setup: bending_dual_arm,bending_arm12
      compliance: none,joint,lateral
      selector: direct,random
      seed: range(0,20)
