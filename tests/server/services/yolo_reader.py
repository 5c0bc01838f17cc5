"""Run by the YOLO export test in a process of its own: ultralytics patches ``PIL.Image.open`` and ``torch.save``
when it is imported, which would change every later test in the same process.

    python tests/server/services/yolo_reader.py DATA.yaml   →   JSON on stdout
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def main(yaml_path: str) -> None:
    from ultralytics.data.utils import check_det_dataset, img2label_paths, verify_image_label
    from ultralytics.utils import USER_CONFIG_DIR

    data = check_det_dataset(yaml_path)
    names = {int(k): v for k, v in data["names"].items()}
    splits: dict[str, list[dict[str, object]]] = {}
    for split in ("train", "val", "test"):
        if split not in data:
            continue
        images = sorted(p for p in Path(data[split]).rglob("*") if p.suffix == ".png")
        rows = []
        for image, label in zip(images, img2label_paths([str(p) for p in images]), strict=True):
            *_, nm, nf, ne, nc, msg = verify_image_label((str(image), label, "", False, len(names), 0, 0, False))
            rows.append(
                {
                    "image": str(image),
                    "label": label,
                    "missing": nm,
                    "found": nf,
                    "empty": ne,
                    "corrupt": nc,
                    "msg": msg,
                }
            )
        splits[split] = rows
    json.dump({"config_dir": str(USER_CONFIG_DIR), "keys": sorted(data), "names": names, "splits": splits}, sys.stdout)


if __name__ == "__main__":
    main(sys.argv[1])
