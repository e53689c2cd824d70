"""Building the policy library: which task vectors w to learn policies for (issue 23).

linear_support.py  optimistic linear support (OLS, Roijers et al. 2015), the loop of
                   SFOLS (Alegre et al. 2022): corner weights of the current value
                   vectors' upper surface, visited by their optimistic improvement.
"""
