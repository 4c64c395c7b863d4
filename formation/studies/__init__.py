"""Studies: optimisation problems, the optimisers run on them, and what they report.

Modules
-------
``problem``            a scenario's optimisation problem, evaluated in batches (``Problem``)
``optimisation_run``   one optimiser run: its run directory, resumable (``run_study``)
``optimize``           ``formation.optimize``: one study, its report (``StudyReport``)
``compare``            ``formation.compare``: every method on one budget and seeds
``stability``          ``formation.analyze``: the linearised stability analysis of a design
``pareto``             ``formation.pareto``: the trade-off studies (a package)
"""
