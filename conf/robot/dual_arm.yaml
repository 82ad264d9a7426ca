# Built-in tree, docs/body.md: a 3-joint torso carrying two 7-joint arms, a marker on each hand;
# every observation measures whichever hands are seen.
name: dual_arm
path: null
known: null              # tree blocks that are known, not learned: fnmatch patterns, e.g. [neck_*, '*_eye', '*.mount']
