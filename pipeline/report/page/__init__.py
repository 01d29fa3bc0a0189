"""How a report reads: numbers in cells and tables (:mod:`~.cells`), its Markdown as HTML
(:mod:`~.markdown`), the self-contained page ``index.html`` (:mod:`~.html`; any Markdown as
such a page: :func:`~.html.markdown_page`), its style sheet and sorting script
(:mod:`~.script`) and the cells that link to a run's own page (:mod:`~.run_links`)."""
