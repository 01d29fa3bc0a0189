"""The ablation's decomposition of a decrease into its steps (:mod:`~.steps`), its sentences
(:mod:`~.sentences`), its figure (:mod:`~.figures`) and its part of a report (:mod:`~.report`)."""
