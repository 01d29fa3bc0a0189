"""A page per named run (``report/runs/``): the best-J, median and worst runs a report's
tables and claims name, each with its seeds, settings, stored metrics, a figure from a
re-simulation and the ``mc trace`` command that reproduces it. Where a page lives is
:func:`~.names.run_page` alone, so that every link to it is written the same way."""
