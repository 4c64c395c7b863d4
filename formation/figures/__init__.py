"""Figures of a run: paths, settling error, convergence, potential field, animation.

Every figure is drawn on matplotlib's non-interactive Agg canvas without
touching pyplot's global state (see :mod:`formation.figures.canvas`), so the
functions work headless and never change an interactive user's backend.
matplotlib is imported inside the functions; importing this package is cheap.

Modules
-------
``canvas``       new figures, agent styles, the run's timeline (switch, settling)
``paths``        agents' and leader's paths with snapshots and an avoidance zoom (Figs. 1, 5)
``error``        settling error of one or more designs, clock start and settling marked (Fig. 4)
``convergence``  best objective so far against evaluations (Figs. 6, 7)
``field``        the potential an agent sees (Fig. 2)
``animation``    the swarm moving, as GIF or MP4
``safety``       closest approaches, saturation, peak speed of a recorded run
``run_figures``  the figures a command writes into its run directory
"""
