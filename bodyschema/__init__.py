"""bodyschema: a robot learns its own kinematic model from 3-D observations of its hand.

Data flow: robots → observations → estimators ⇄ selectors → metrics → results (CSV).
"""

__version__ = "0.1.0"
