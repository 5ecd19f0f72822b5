"""Model building: fits skin models, eigenspaces, templates, classifiers and thresholds; evaluates
them."""
