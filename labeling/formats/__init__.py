"""Dataset formats around one polygon model: COCO, LabelMe, semantic masks, BOP, YOLO, CVAT."""
