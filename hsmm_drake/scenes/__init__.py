"""Scene builders: scenarios as data, turned into Drake diagrams."""
