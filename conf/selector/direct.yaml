# DIRECT-L (nlopt) on the joint box, maximising the expected information gain (the paper's selector).
name: direct
_target_: bodyschema.selectors.direct.DirectSelector
criterion: a_opt          # a_opt | a_opt_weighted | v_opt | d_opt
criterion_params: {}      # e.g. {length_scale_m: 0.3} for a_opt_weighted, {n_reference: 100} for v_opt
max_evals: 1000           # criterion evaluations per selection (see the README's quality benchmark)
algorithm: GN_DIRECT_L    # or another nlopt DIRECT variant (GN_DIRECT, GN_DIRECT_L_RAND, ...)
box_map: linear           # unit cube -> joint box: linear (the paper's) or cosine (reaches the limits sooner)
