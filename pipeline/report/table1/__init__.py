"""A plain study's report (Table I and what goes with it): the best-J rows and their tables
(:mod:`~.tables`), the comparison sentences (:mod:`~.sentences`), the best-of-N curve
(:mod:`~.best_of_n`), another study's best weights re-run (:mod:`~.weights_from`), the figures
(:mod:`~.figures`) and the whole report (:mod:`~.report`)."""
