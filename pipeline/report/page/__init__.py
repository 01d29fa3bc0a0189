"""How a report reads: numbers in cells and tables (:mod:`~.cells`), its Markdown as HTML
(:mod:`~.markdown`) and the self-contained page ``index.html`` (:mod:`~.html`)."""
