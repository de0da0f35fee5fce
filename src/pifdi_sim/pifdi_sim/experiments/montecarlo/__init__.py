"""The Monte Carlo of the paper (Case 2): ``pifdi-montecarlo``."""
