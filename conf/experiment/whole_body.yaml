# @package _global_
# The whole body (docs/body.md): two arms on a shared torso (dual_arm, a fixed tracker), the humanoid
# learning its head and eyes (baltazar_humanoid, head servoing) and iCub's upper body (icub_upper, head
# cameras), each with DIRECT-L and random selection, 20 seeds. Run: bodyschema-run -m experiment=whole_body
# The reference with the paper's known head and eyes, DIRECT-L only, into the same folder:
#   bodyschema-run -m experiment=whole_body hydra.sweeper.params.setup=humanoid_known_head hydra.sweeper.params.selector=direct
n_heldout: 300

hydra:
  sweep:
    dir: multirun/whole_body
  sweeper:
    params:
      setup: dual_arm,humanoid,icub_upper
      selector: direct,random
      seed: range(0,20)
