"""The bodies of the ``mc`` commands, one module per command, loaded only when it runs.

:mod:`resnet_mc.pipeline.cli` declares the commands and their options (all that ``mc
--help`` needs) and imports a command's module here only when that command is called, as
pip's command line does, so that asking for help, or for the status of a study, does not
load Numba, the kernels, pandas or matplotlib. :mod:`.common` holds what the commands share:
the consoles, the exit statuses and the one-line refusals.
"""
