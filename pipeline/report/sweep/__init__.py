"""A swept study's report: the numbers per grid point (:mod:`~.grid`), the paper's claim in
sentences (:mod:`~.claim`), ``sensitivity.md`` (:mod:`~.markdown`), the figures against each
swept setting (:mod:`~.figures`) and the whole report (:mod:`~.report`)."""
