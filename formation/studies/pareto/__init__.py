"""Pareto studies: settling time against clearance (or any metrics), one seed or several.

Modules
-------
``study``      ``formation.pareto``: options checked, one seed or several, the run directory
``front``      one NSGA study: the evolving population, its record, the final ``Front``
``dominance``  non-dominated points, the knee, hypervolume
``extremes``   start designs and single-objective searches for each end of the front
``refine``     local steps from the front's designs
``seeds``      several seeds: the spread of the ends and the hypervolume
"""
