"""Scenarios: a YAML file in, a validated :class:`~formation.scenario.loading.Scenario` out.

Modules
-------
``loading``         the file or bundled name -> :class:`Scenario` (``load_scenario``, ``build``)
``overrides``       ``--set PATH=VALUE`` written into the parsed tree before validation
``validation``      the located tree checked against ``Param`` declarations (``Where``)
``sections``        each section of the file parsed into built components
``design``          the design vector: variables, targets, bounds (``DesignMap``)
``design_section``  the ``design`` section parsed into a ``DesignMap``
``initial``         the agents' initial conditions
``metric_names``    one name per metric, and the aliases accepted on input
``objective``       what an optimiser minimises and how failures count
``robust_spec``     a statistic over draws (``Statistic``, ``RobustSpec``)
``uncertainty``     which fields vary and how they are drawn

The public names are exported by :mod:`formation` (``formation.load_scenario``,
``formation.Scenario``, ``formation.RobustSpec``).
"""
