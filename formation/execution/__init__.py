"""Where a batch of simulations runs: in process, a process pool, or Dask.

Modules
-------
``executors``  ``Job`` (a scenario as plain data, design rows, a backend name), the
               executors that split it into chunks and keep the order, ``make_executor``
``cluster``    joining a Dask scheduler: ``--scheduler`` parsed, a bounded probe and connect,
               workers awaited and checked for the toolkit
"""
