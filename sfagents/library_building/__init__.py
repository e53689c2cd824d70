"""Building the policy library: which task vectors w to learn policies for (issue 23).

linear_support.py  optimistic linear support (OLS, Roijers et al. 2015), the loop of
                   SFOLS (Alegre et al. 2022): corner weights of the current value
                   vectors' upper surface, visited by their optimistic improvement.
methods.py         what each method asks next: sfols, gpi_ls (Alegre et al. 2023),
                   random, extremes.
builder.py         the `build_library` job: learned SFs as the oracle, every seed its own
                   library, GPI over it scored (EUM, hypervolume, against exact optima).
"""
