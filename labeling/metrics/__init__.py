"""Metrics of the two papers: Table II of the brand-name paper, NimbRo's F1 scores, COCO AP."""
