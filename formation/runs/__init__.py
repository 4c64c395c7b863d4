"""Run directories and what is read back from them.

Modules
-------
``directory``  a run directory: its identity (``run.json``), its lock, its notes
``records``    the evaluation rows of an optimisation run (``evaluations.csv``), resumable
``reader``     a finished run read back (``open_run``, ``RunRecord``)
``report``     a run folder turned into one self-contained HTML page (``formation report``)
"""
