"""Maintainer tools: checks and measurements for reviewing a change (rows of two evaluate runs,
trajectory fingerprints, step and starter costs, paired and mean scores). Each runs as
``python -m freepistonstart.maintainer.<name> --help``."""
