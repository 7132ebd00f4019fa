"""Labelled image folders: YOLO TXT, VOC XML (LabelImg), and the simulator's renders.

A folder in YOLO TXT form has ``images/NAME.png|jpg`` and ``labels/NAME.txt`` with one line
``class cx cy w h`` per box (normalised to the image size); ``classes.txt`` may name the
classes. A VOC folder has ``NAME.xml`` files (``<object><name>``, ``<bndbox>`` with xmin
ymin xmax ymax in pixels, 1-based as LabelImg writes them) beside or under ``Annotations/``,
images beside them or under ``JPEGImages/``. ``training/render.py`` writes YOLO TXT folders.
Boxes in records are [x1, y1, x2, y2] in pixel edges (pixel (r, c) covers x in [c, c + 1)).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kinematics.errors import BadInput

__all__ = ["LabelledImage", "load_folder", "load_voc", "load_yolo", "write_yolo"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")


@dataclass(frozen=True)
class LabelledImage:
    """One image file and its boxes: (K, 4) [x1, y1, x2, y2] px and (K,) class indices."""

    path: Path
    boxes: np.ndarray
    classes: np.ndarray


def _size(path: Path) -> tuple[int, int]:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise BadInput(path, "cannot read the image")
    return img.shape[1], img.shape[0]


def load_yolo(folder: str | Path) -> list[LabelledImage]:
    """Every image of a YOLO TXT folder (see the module docstring).

    An image without a label file has no boxes.
    """
    folder = Path(folder)
    img_dir = folder / "images" if (folder / "images").is_dir() else folder
    lab_dir = folder / "labels" if (folder / "labels").is_dir() else folder
    out = []
    for p in sorted(img_dir.iterdir()):
        if p.suffix.lower() not in IMAGE_SUFFIXES:
            continue
        lab = lab_dir / (p.stem + ".txt")
        rows = []
        if lab.is_file():
            w, h = _size(p)
            for n, line in enumerate(lab.read_text().splitlines(), 1):
                if not line.strip():
                    continue
                parts = line.split()
                try:
                    c, cx, cy, bw, bh = int(parts[0]), *map(float, parts[1:5])
                except (ValueError, IndexError) as e:
                    raise BadInput(lab, f"line {n}: expected 'class cx cy w h', got {line!r}") from e
                rows.append((c, (cx - bw / 2) * w, (cy - bh / 2) * h, (cx + bw / 2) * w, (cy + bh / 2) * h))
        arr = np.array(rows, float).reshape(-1, 5)
        out.append(LabelledImage(p, arr[:, 1:], arr[:, 0].astype(int)))
    if not out:
        raise BadInput(folder, f"no images ({', '.join(IMAGE_SUFFIXES)}) found")
    return out


def load_voc(folder: str | Path, classes: tuple[str, ...] = ("arch",)) -> list[LabelledImage]:
    """Every annotated image of a VOC XML folder; objects of other classes raise ``BadInput``."""
    import xml.etree.ElementTree as ET

    folder = Path(folder)
    ann = folder / "Annotations" if (folder / "Annotations").is_dir() else folder
    out = []
    for x in sorted(ann.glob("*.xml")):
        try:
            root = ET.parse(x).getroot()
        except ET.ParseError as e:
            raise BadInput(x, f"not valid XML: {e}") from e
        name = root.findtext("filename") or x.stem
        cands = [ann / name, folder / name, folder / "JPEGImages" / name]
        cands += [d / (x.stem + s) for d in (ann, folder, folder / "JPEGImages") for s in IMAGE_SUFFIXES]
        img = next((c for c in cands if c.is_file()), None)
        if img is None:
            raise BadInput(x, f"image {name!r} not found beside it or under JPEGImages/")
        rows = []
        for obj in root.iter("object"):
            label = (obj.findtext("name") or "").strip()
            if label not in classes:
                raise BadInput(x, f"object class {label!r} is not one of {', '.join(classes)}")
            bb = obj.find("bndbox")
            try:
                x1, y1, x2, y2 = (float(bb.findtext(k)) for k in ("xmin", "ymin", "xmax", "ymax"))
            except (TypeError, ValueError, AttributeError) as e:
                raise BadInput(x, "bndbox needs numeric xmin, ymin, xmax, ymax") from e
            rows.append((classes.index(label), x1 - 1, y1 - 1, x2, y2))
        arr = np.array(rows, float).reshape(-1, 5)
        out.append(LabelledImage(img, arr[:, 1:], arr[:, 0].astype(int)))
    if not out:
        raise BadInput(folder, "no VOC .xml annotations found")
    return out


def load_folder(folder: str | Path, classes: tuple[str, ...] = ("arch",)) -> list[LabelledImage]:
    """A YOLO TXT or a VOC XML folder, whichever it is."""
    folder = Path(folder)
    if not folder.is_dir():
        raise BadInput(folder, "not a folder")
    if (folder / "Annotations").is_dir() or any(folder.glob("*.xml")):
        return load_voc(folder, classes)
    return load_yolo(folder)


def write_yolo(folder: str | Path, name: str, image: np.ndarray, boxes: np.ndarray,
               classes: np.ndarray | None = None) -> None:
    """Write one image (PNG) and its YOLO label file into ``folder``."""
    import cv2

    folder = Path(folder)
    (folder / "images").mkdir(parents=True, exist_ok=True)
    (folder / "labels").mkdir(parents=True, exist_ok=True)
    h, w = image.shape[:2]
    cv2.imwrite(str(folder / "images" / f"{name}.png"), image)
    b = np.asarray(boxes, float).reshape(-1, 4)
    c = np.zeros(len(b), int) if classes is None else np.asarray(classes, int)
    lines = [f"{k} {(x1 + x2) / 2 / w:.6f} {(y1 + y2) / 2 / h:.6f} {(x2 - x1) / w:.6f} {(y2 - y1) / h:.6f}"
             for k, (x1, y1, x2, y2) in zip(c, b, strict=True)]
    (folder / "labels" / f"{name}.txt").write_text("\n".join(lines) + ("\n" if lines else ""))
