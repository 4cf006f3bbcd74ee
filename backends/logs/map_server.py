"""ROS map_server maps (YAML + PGM/PNG image) as :class:`OccupancyGrid` (clause 10).

The map_server convention: ``image`` (relative to the YAML), ``resolution`` (m/cell),
``origin`` ``[x, y, yaw_rad]`` of the lower-left pixel, ``negate``, ``occupied_thresh``,
``free_thresh`` and ``mode`` (``trinary`` default, ``scale`` or ``raw``). With
``p = (255 - v) / 255`` (``v / 255`` when negated): ``p > occupied_thresh`` -> 100,
``p < free_thresh`` -> 0, otherwise unknown (-1) in trinary mode or the scaled value
1..99 in scale mode; raw mode keeps ``v``. Image row 0 is the top of the map.
:func:`write_map_server` writes the trinary form (binary PGM, ``negate: 0``).
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np
from isoplan.spec.errors import BackendProtocolError, BackendUnavailable
from isoplan.spec.trial import OccupancyGrid

_PNM_HEADER = re.compile(
    rb"\A(P[25])(?:\s+|#[^\n]*\n)+(\d+)(?:\s+|#[^\n]*\n)+(\d+)(?:\s+|#[^\n]*\n)+(\d+)\s"
)


def read_map_server(yaml_path: str | Path) -> OccupancyGrid:
    """Read a map_server YAML and its image; raises ``BackendProtocolError`` when malformed."""
    import yaml

    yaml_path = Path(yaml_path)
    try:
        meta = yaml.safe_load(yaml_path.read_text(encoding="utf-8"))
        image = yaml_path.parent / str(meta["image"])
        resolution = float(meta["resolution"])
        ox, oy, yaw = (float(v) for v in meta["origin"])
    except OSError as exc:
        raise BackendUnavailable(f"cannot read map {yaml_path}: {exc}") from exc
    except (yaml.YAMLError, KeyError, TypeError, ValueError) as exc:
        raise BackendProtocolError(f"{yaml_path}: not a map_server YAML (image, resolution, origin): {exc}") from exc  # fmt: skip
    values = _image(image)
    mode = str(meta.get("mode", "trinary"))
    if mode == "raw":
        data = values.astype(np.int16)
    else:
        p = values / 255.0 if int(meta.get("negate", 0)) else (255.0 - values) / 255.0
        occ, free = float(meta.get("occupied_thresh", 0.65)), float(meta.get("free_thresh", 0.196))
        data = np.full(values.shape, -1, np.int16)
        if mode == "scale":
            middle = (p >= free) & (p <= occ)
            data[middle] = np.rint(1 + 98 * (p[middle] - free) / (occ - free)).astype(np.int16)
        elif mode != "trinary":
            raise BackendProtocolError(
                f"{yaml_path}: unknown map mode {mode!r} (trinary, scale, raw)"
            )
        data[p > occ] = 100
        data[p < free] = 0
    return OccupancyGrid(
        data=np.clip(data, -1, 100).astype(np.int8)[::-1].copy(),
        resolution=resolution,
        origin=(ox, oy, math.degrees(yaw)),
    )


def _image(path: Path) -> np.ndarray:
    """Grey values 0..255 of a PGM (P5/P2) or PNG image, row 0 at the top."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise BackendUnavailable(f"cannot read map image {path}: {exc}") from exc
    if path.suffix.lower() == ".png":
        import io

        from matplotlib.image import imread

        img = imread(io.BytesIO(raw), format="png")
        grey = img[..., :3].mean(axis=-1) if img.ndim == 3 else img
        return np.rint(grey * 255.0) if grey.dtype.kind == "f" else grey.astype(np.float64)
    m = _PNM_HEADER.match(raw)
    if m is None:
        raise BackendProtocolError(f"{path}: not a PGM image (P5 or P2)")
    kind, w, h, maxval = m.group(1), int(m.group(2)), int(m.group(3)), int(m.group(4))
    body = raw[m.end() :]
    if kind == b"P5":
        if maxval > 255 or len(body) < w * h:
            raise BackendProtocolError(f"{path}: PGM of {w} x {h} with maxval {maxval} is truncated or 16-bit")  # fmt: skip
        values = np.frombuffer(body, np.uint8, count=w * h)
    else:
        values = np.array(body.split(), dtype=np.int64)
        if values.size != w * h:
            raise BackendProtocolError(f"{path}: ASCII PGM holds {values.size} values, header says {w} x {h}")  # fmt: skip
    return values.reshape(h, w).astype(np.float64) * (255.0 / maxval)


def write_map_server(
    grid: OccupancyGrid, stem: str, *, occupied_thresh: float = 0.65, free_thresh: float = 0.196
) -> tuple[str, str]:
    """Write ``<stem>.pgm`` and ``<stem>.yaml`` (ROS map_server, trinary); returns both paths:
    occupancy >= ``occupied_thresh`` -> 0 (black), <= ``free_thresh`` -> 254, else 205."""
    os.makedirs(os.path.dirname(stem) or ".", exist_ok=True)
    data = np.asarray(grid.data)
    img = np.full(data.shape, 205, dtype=np.uint8)  # unknown
    occ = data >= 0
    prob = np.where(occ, data, 0) / 100.0
    img[occ & (prob >= occupied_thresh)] = 0
    img[occ & (prob <= free_thresh)] = 254
    img = img[::-1]  # image row 0 is the top (max y)
    pgm = stem + ".pgm"
    with open(pgm, "wb") as fh:
        fh.write(f"P5\n{img.shape[1]} {img.shape[0]}\n255\n".encode("ascii"))
        fh.write(img.tobytes())
    yaml_path = stem + ".yaml"
    ox, oy, oth = grid.origin
    with open(yaml_path, "w", encoding="utf-8") as fh:
        fh.write(
            f"image: {os.path.basename(pgm)}\n"
            f"mode: trinary\n"
            f"resolution: {grid.resolution:.6g}\n"
            f"origin: [{ox:.6g}, {oy:.6g}, {math.radians(oth):.6g}]\n"
            f"negate: 0\n"
            f"occupied_thresh: {occupied_thresh}\n"
            f"free_thresh: {free_thresh}\n"
        )
    return yaml_path, pgm
