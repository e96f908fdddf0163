"""rrr_drake: dynamics of redundantly actuated planar n-RRR parallel robots.

Implements Gao & Zhang (2014), "Optimum of driving force for 4-RRR redundant parallel robot",
and verifies it against a Drake MultibodyPlant with loop-closing constraints.
"""

__version__ = "0.1.0"
