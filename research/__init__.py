"""Studies behind the research notes (docs/research/): run each from the checkout root as
``python -m research.<name>``; docs/research/index.md lists them with their questions and results.
Not installed with the package."""
