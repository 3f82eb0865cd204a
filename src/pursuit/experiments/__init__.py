"""Many runs at once: sweeps of configurations (:mod:`.sweep`), on a Dask cluster
(:mod:`.cluster`), and the reproduction of the paper's figures and claims (:mod:`.reproduce`)."""
